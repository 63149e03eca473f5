/* The conservative segment check of lstm_planner_core.expert.CellWalkChecker in C.
 *
 * The same algorithm and the same double arithmetic as CellWalkChecker.segment_blocked and
 * point_blocked (compiled without FMA contraction; nearbyint rounds half to even as Python's
 * round does), so both give the same verdict on every segment; tests compare them.
 */
#include <math.h>
#include <stdint.h>

typedef struct {
    int64_t cols, rows;
    int64_t stride;          /* cols + 2: the cell table is padded by one blocked ring */
    int64_t corner_stride;   /* cols + 1 */
    double tol;              /* cells within this distance of a segment count as touched */
    const uint8_t *cell;     /* [(rows + 2) * (cols + 2)] */
    const uint8_t *corner;   /* [(rows + 1) * (cols + 1)]: any of the 4 cells blocked */
    const double *clear;     /* [(rows + 2) * (cols + 2)]: lower bound on the clearance */
} Grid;

static int point_blocked(const Grid *g, double cx, double cy)
{
    const double tol = g->tol;
    if (!(0.0 <= cx && cx <= (double)g->cols && 0.0 <= cy && cy <= (double)g->rows))
        return 1;
    const double fx = floor(cx), fy = floor(cy);
    if (tol < cx - fx && cx - fx < 1.0 - tol && tol < cy - fy && cy - fy < 1.0 - tol)
        return g->cell[((int64_t)fy + 1) * g->stride + (int64_t)fx + 1];
    const int64_t y_hi = (int64_t)floor(cy + tol), x_hi = (int64_t)floor(cx + tol);
    for (int64_t iy = (int64_t)floor(cy - tol); iy <= y_hi; ++iy)
        for (int64_t ix = (int64_t)floor(cx - tol); ix <= x_hi; ++ix)
            if (g->cell[(iy + 1) * g->stride + ix + 1])
                return 1;
    return 0;
}

/* Amanatides-Woo set-up along one axis: the cell step, the parameter distance between grid
 * lines, and the parameter of the first grid line crossed (t in [0, 1] along the segment). */
static void walk_axis(double d, int64_t i, double p0, int64_t *step, double *t_delta,
                      double *t_next)
{
    if (d > 0.0) {
        *step = 1; *t_delta = 1.0 / d; *t_next = ((double)(i + 1) - p0) / d;
    } else if (d < 0.0) {
        *step = -1; *t_delta = -1.0 / d; *t_next = ((double)i - p0) / d;
    } else {
        *step = 0; *t_delta = INFINITY; *t_next = INFINITY;
    }
}

static int segment_blocked(const Grid *g, double x0, double y0, double x1, double y1)
{
    if (point_blocked(g, x1, y1) || point_blocked(g, x0, y0))
        return 1;
    const double dx = x1 - x0, dy = y1 - y0;
    const double mx = 0.5 * (x0 + x1), my = 0.5 * (y0 + y1);
    const double half = 0.5 * sqrt(dx * dx + dy * dy);
    if (half < g->clear[((int64_t)my + 1) * g->stride + (int64_t)mx + 1])
        return 0;
    const double tol = g->tol;
    int64_t ix = (int64_t)floor(x0), iy = (int64_t)floor(y0);
    int64_t step_x, step_y;
    double t_dx, t_x, t_dy, t_y;
    walk_axis(dx, ix, x0, &step_x, &t_dx, &t_x);
    walk_axis(dy, iy, y0, &step_y, &t_dy, &t_y);
    for (;;) {
        if (t_x <= t_y) {
            if (t_x > 1.0)
                return 0;
            const int64_t line_x = step_x > 0 ? ix + 1 : ix;   /* the vertical line crossed */
            const double y = y0 + t_x * dy;
            const double ry = nearbyint(y);
            if (fabs(y - ry) <= tol && g->corner[(int64_t)ry * g->corner_stride + line_x])
                return 1;
            ix += step_x;
            t_x += t_dx;
        } else {
            if (t_y > 1.0)
                return 0;
            const int64_t line_y = step_y > 0 ? iy + 1 : iy;
            const double x = x0 + t_y * dx;
            const double rx = nearbyint(x);
            if (fabs(x - rx) <= tol && g->corner[line_y * g->corner_stride + (int64_t)rx])
                return 1;
            iy += step_y;
            t_y += t_dy;
        }
        if (g->cell[(iy + 1) * g->stride + ix + 1])
            return 1;
    }
}

/* blocked[i] = segment starts[i] -> ends[i] (cell coordinates, [n, 2], finite) is blocked. */
void lp_segments_blocked(const Grid *g, int64_t n, const double *starts, const double *ends,
                         uint8_t *blocked)
{
    for (int64_t i = 0; i < n; ++i)
        blocked[i] = (uint8_t)segment_blocked(g, starts[2 * i], starts[2 * i + 1],
                                              ends[2 * i], ends[2 * i + 1]);
}

/* blocked[i] = point points[i] (cell coordinates, [n, 2]) is within tol of a blocked cell. */
void lp_points_blocked(const Grid *g, int64_t n, const double *points, uint8_t *blocked)
{
    for (int64_t i = 0; i < n; ++i)
        blocked[i] = (uint8_t)point_blocked(g, points[2 * i], points[2 * i + 1]);
}
