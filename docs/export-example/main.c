#include <stdio.h>
#include "disc_filter.h"

int main(void) {
    static disc_filter_workspace ws;        /* all the filter's memory */
    if (disc_filter_init(&ws) != 0) return 1;
    const double x[4] = {-0.6, 0.25, 0.6, 0.0}; /* heading for the disc at (0.3, 0.2) */
    const double u_nom[2] = {1.0, 0.0}, params[3] = {0.3, 0.2, 0.5};
    double u[2], diag[DISC_FILTER_N_DIAG];
    int status;
    disc_filter_step(&ws, 0.0, x, u_nom, params, u, &status);
    disc_filter_diagnostics(&ws, diag);
    printf("status %d u = (%.4f, %.4f) b = %.4f\n", status, u[0], u[1],
           diag[DISC_FILTER_DIAG_B_OFFSET]);
    disc_filter_free(&ws);
    return 0;
}
