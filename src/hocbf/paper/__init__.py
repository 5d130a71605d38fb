"""The seed paper's apparatus, built on the library like any user's code.

Not part of the core (``hocbf.core``, ``filters``, ``qp``, ``sim``), which never imports it:

* :mod:`hocbf.paper.scenarios`: the Section 5 arm experiments (case 1, case 2, the input
  bound study, stress variants) and the point-mass scenarios, run with each method;
* :mod:`hocbf.paper.reproduce`: ``hocbf reproduce``, every figure and table;
* :mod:`hocbf.paper.stress`, :mod:`hocbf.paper.authority`: ``hocbf stress`` sweeps;
  :mod:`hocbf.paper.theorem1`: Theorem 1 measured over sampled states;
* :mod:`hocbf.paper.figures`: the paper's figures, from ``RunResult`` values;
* :mod:`hocbf.paper.families`: the built-in study families ``arm`` and ``point_mass``
  (users of :class:`hocbf.studies.Family`; the arm's filters on runtime parameters in
  :mod:`hocbf.paper.arm_shared`);
* :mod:`hocbf.paper.experiments`: scripts behind docs/findings.md
  (``python -m hocbf.paper.experiments.<name>``).
"""
