/* The planner's complete search: A* on the blocked grid, and string pulling of its path.
 *
 * Moves go between the centres of 8-connected free cells; a diagonal move needs both cells
 * beside it free (the segment between the two centres passes through their shared corner,
 * which touches all four cells). Every move is therefore free under the project's exact rule
 * (a segment touching a blocked cell's closed square collides), and as any free continuous path
 * crosses from cell to cell through shared edges or fully free corners, the search finds a path
 * exactly when one exists. Costs are 1 (straight) and sqrt(2) (diagonal); the octile distance
 * is an admissible and consistent heuristic, so the path is a shortest 8-connected one.
 *
 * Deterministic: a fixed neighbour order, and ties of f broken towards larger g (then by the
 * order of insertion into the binary heap, which is itself deterministic).
 *
 * The workspace (g, parents, stamps, heap) is allocated once per map and reused: a search
 * touches only the cells it reaches, never clears the whole grid (generation stamps).
 *
 * Pulling checks segments with a conservative cell walk: a segment is blocked when a cell
 * within TOL cells of it is blocked or outside the grid, so a pulled path is free under the
 * exact rule (the planner checks it once more with the exact rule, last).
 */
#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define SQRT2 1.41421356237309504880f
#define TOL 1e-6

typedef struct {
    float f, g;
    int32_t node;
} Item;

typedef struct {
    float g;
    int32_t parent;
    uint32_t stamp;              /* 2 * gen: reached (g and parent valid), 2 * gen + 1: closed */
} Node;

typedef struct {
    int64_t rows, cols, stride;  /* stride = cols + 2: the grid is padded by a blocked ring */
    int64_t size;                /* (rows + 2) * stride */
    uint8_t *free;               /* [size] 1 = free */
    Node *node;                  /* [size] */
    uint32_t gen;
    Item *heap;
    int64_t heap_size, heap_cap;
    int32_t *path;               /* [size]: the last search's cells, start first */
    int64_t expanded;            /* nodes expanded by the last search */
    double *points;              /* the last plan's pulled points [n, 2] */
    int64_t points_cap;
    double *batch;               /* the last lp_search_plan_many's points [total, 2] */
    int64_t batch_cap;
} Search;

/* A new search workspace for the bool mask blocked[rows * cols] (row-major, row = y). */
Search *lp_search_new(const uint8_t *blocked, int64_t rows, int64_t cols)
{
    if (rows <= 0 || cols <= 0 || (rows + 2) * (cols + 2) >= INT32_MAX)
        return NULL;
    Search *s = calloc(1, sizeof(Search));
    if (!s)
        return NULL;
    s->rows = rows;
    s->cols = cols;
    s->stride = cols + 2;
    s->size = (rows + 2) * s->stride;
    s->free = calloc((size_t)s->size, 1);
    s->node = calloc((size_t)s->size, sizeof(Node));
    s->path = malloc((size_t)s->size * sizeof(int32_t));
    s->heap_cap = 1024;
    s->heap = malloc((size_t)s->heap_cap * sizeof(Item));
    if (!s->free || !s->node || !s->path || !s->heap) {
        free(s->free); free(s->node); free(s->path); free(s->heap); free(s);
        return NULL;
    }
    for (int64_t r = 0; r < rows; ++r)
        for (int64_t c = 0; c < cols; ++c)
            s->free[(r + 1) * s->stride + c + 1] = blocked[r * cols + c] ? 0 : 1;
    s->gen = 1;
    return s;
}

void lp_search_free(Search *s)
{
    if (!s)
        return;
    free(s->free); free(s->node); free(s->path); free(s->heap); free(s->points); free(s->batch);
    free(s);
}

int64_t lp_search_expanded(const Search *s) { return s->expanded; }

const int32_t *lp_search_path(const Search *s) { return s->path; }

const double *lp_search_points(const Search *s) { return s->points; }

static inline int before(const Item *a, const Item *b)
{
    return a->f < b->f || (a->f == b->f && a->g > b->g);
}

static int heap_push(Search *s, float f, float g, int32_t node)
{
    if (s->heap_size == s->heap_cap) {
        int64_t cap = s->heap_cap * 2;
        Item *grown = realloc(s->heap, (size_t)cap * sizeof(Item));
        if (!grown)
            return 0;
        s->heap = grown;
        s->heap_cap = cap;
    }
    Item item = {f, g, node};
    int64_t i = s->heap_size++;
    while (i > 0) {
        int64_t up = (i - 1) >> 1;
        if (!before(&item, &s->heap[up]))
            break;
        s->heap[i] = s->heap[up];
        i = up;
    }
    s->heap[i] = item;
    return 1;
}

static Item heap_pop(Search *s)
{
    Item top = s->heap[0];
    Item last = s->heap[--s->heap_size];
    int64_t i = 0, n = s->heap_size;
    for (;;) {
        int64_t child = 2 * i + 1;
        if (child >= n)
            break;
        if (child + 1 < n && before(&s->heap[child + 1], &s->heap[child]))
            ++child;
        if (!before(&s->heap[child], &last))
            break;
        s->heap[i] = s->heap[child];
        i = child;
    }
    if (n > 0)
        s->heap[i] = last;
    return top;
}

static inline float octile(int64_t dx, int64_t dy)
{
    dx = dx < 0 ? -dx : dx;
    dy = dy < 0 ? -dy : dy;
    const int64_t lo = dx < dy ? dx : dy, hi = dx < dy ? dy : dx;
    return (float)(hi - lo) + SQRT2 * (float)lo;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Reached with g from u: relax v (padded index at padded (vx, vy)) and queue it. Returns 0
 * when memory ran out. */
static inline int relax(Search *s, uint32_t reached, uint32_t closed, int32_t u, int32_t v,
                        float g, int64_t vx, int64_t vy, int64_t gx, int64_t gy)
{
    Node *nv = &s->node[v];
    if (nv->stamp == closed || (nv->stamp == reached && g >= nv->g))
        return 1;
    nv->g = g;
    nv->parent = u;
    nv->stamp = reached;
    return heap_push(s, g + octile(vx - gx, vy - gy), g, v);
}

/* The path's cells from the parents, start first; returns their number. */
static int64_t trace(Search *s, int32_t goal)
{
    int64_t n = 0;
    for (int32_t v = goal; v != -1; v = s->node[v].parent)
        s->path[n++] = v;
    for (int64_t i = 0; i < n / 2; ++i) {
        int32_t t = s->path[i];
        s->path[i] = s->path[n - 1 - i];
        s->path[n - 1 - i] = t;
    }
    return n;
}

/* Empty the heap and queue the start cell (g = 0). Returns 0 when memory ran out. */
static int open_start(Search *s, int32_t start, int64_t gx, int64_t gy, uint32_t reached)
{
    const int64_t W = s->stride;
    s->heap_size = 0;
    s->node[start].g = 0.0f;
    s->node[start].parent = -1;
    s->node[start].stamp = reached;
    return heap_push(s, octile(start % W - gx, start / W - gy), 0.0f, start);
}

/* The next heap entry that is still current (not closed, not superseded by a lower g),
 * closed now; 0 when the heap is empty. */
static int pop_open(Search *s, uint32_t closed, Item *out)
{
    while (s->heap_size > 0) {
        const Item it = heap_pop(s);
        Node *nu = &s->node[it.node];
        if (nu->stamp == closed || it.g > nu->g)
            continue;
        nu->stamp = closed;
        *out = it;
        return 1;
    }
    return 0;
}

/* Straight jump from padded (x, y) in direction (dx, 0) or (0, dy): the first cell that is
 * the goal or has a forced neighbour (a free side cell whose cell behind is blocked), or -1
 * where the way is blocked first. */
static inline int32_t jump_straight(const Search *s, int64_t x, int64_t y, int64_t dx,
                                    int64_t dy, int32_t goal)
{
    const int64_t W = s->stride;
    const uint8_t *fr = s->free;
    const int64_t step = dx + dy * W;
    /* the two side directions and the cell behind a side cell */
    const int64_t side = dx ? W : 1;
    int64_t v = y * W + x;
    for (;;) {
        v += step;
        if (!fr[v])
            return -1;
        if (v == goal)
            return (int32_t)v;
        if ((fr[v + side] && !fr[v + side - step]) || (fr[v - side] && !fr[v - side - step]))
            return (int32_t)v;
    }
}

/* Jump point search (Harabor and Grastien) for 8-connected moves without corner cutting:
 * canonical paths go diagonally first, then straight; only jump points enter the heap. The
 * same optimal path lengths as A*; consecutive path cells are joined by straight or diagonal
 * runs of free moves. */
static int64_t jps(Search *s, int32_t start, int32_t goal, double deadline)
{
    const int64_t W = s->stride;
    const uint8_t *fr = s->free;
    const int64_t gx = goal % W, gy = goal / W;
    const uint32_t reached = 2 * s->gen, closed = reached + 1;
    if (!open_start(s, start, gx, gy, reached))
        return -2;
    Item it;
    while (pop_open(s, closed, &it)) {
        const int32_t u = it.node;
        Node *nu = &s->node[u];
        if (u == goal)
            return trace(s, goal);
        if ((++s->expanded & 255) == 1 && now_s() > deadline)
            return -1;
        const int64_t ux = u % W, uy = u / W;
        /* The directions to search from u: all 8 at the start, else the pruned ones. */
        int64_t dirs[8][2];
        int nd = 0;
        if (nu->parent < 0) {
            static const int64_t all[8][2] = {{1, 0}, {-1, 0}, {0, 1}, {0, -1},
                                              {1, 1}, {-1, 1}, {1, -1}, {-1, -1}};
            for (int k = 0; k < 8; ++k) {
                dirs[nd][0] = all[k][0];
                dirs[nd][1] = all[k][1];
                ++nd;
            }
        } else {
            const int64_t px = nu->parent % W, py = nu->parent / W;
            const int64_t dx = (ux > px) - (ux < px), dy = (uy > py) - (uy < py);
            if (dx && dy) {
                dirs[nd][0] = dx; dirs[nd][1] = 0; ++nd;
                dirs[nd][0] = 0; dirs[nd][1] = dy; ++nd;
                dirs[nd][0] = dx; dirs[nd][1] = dy; ++nd;
            } else {
                dirs[nd][0] = dx; dirs[nd][1] = dy; ++nd;
                const int64_t step = dx + dy * W, side = dx ? W : 1;
                for (int sgn = -1; sgn <= 1; sgn += 2) {
                    const int64_t sv = sgn * side;
                    if (fr[u + sv] && !fr[u + sv - step]) {          /* forced neighbour */
                        dirs[nd][0] = dx ? 0 : sgn; dirs[nd][1] = dx ? sgn : 0; ++nd;
                        dirs[nd][0] = dx ? dx : sgn; dirs[nd][1] = dx ? sgn : dy; ++nd;
                    }
                }
            }
        }
        for (int k = 0; k < nd; ++k) {
            const int64_t dx = dirs[k][0], dy = dirs[k][1];
            if (dx && dy) {
                /* Diagonal run: stop where a straight jump from the cell finds a point. */
                int64_t x = ux, y = uy;
                for (;;) {
                    if (!(fr[y * W + x + dx] && fr[(y + dy) * W + x]
                          && fr[(y + dy) * W + x + dx]))
                        break;
                    x += dx;
                    y += dy;
                    const int32_t v = (int32_t)(y * W + x);
                    if (v == goal || jump_straight(s, x, y, dx, 0, goal) >= 0
                        || jump_straight(s, x, y, 0, dy, goal) >= 0) {
                        const int64_t n = x - ux;
                        if (!relax(s, reached, closed, u, v,
                                   it.g + SQRT2 * (float)(n < 0 ? -n : n), x, y, gx, gy))
                            return -2;
                        break;
                    }
                }
            } else {
                const int32_t v = jump_straight(s, ux, uy, dx, dy, goal);
                if (v >= 0) {
                    const int64_t vx = v % W, vy = v / W;
                    const int64_t n = (vx - ux) + (vy - uy);
                    if (!relax(s, reached, closed, u, v, it.g + (float)(n < 0 ? -n : n),
                               vx, vy, gx, gy))
                        return -2;
                }
            }
        }
    }
    return 0;
}

/* Plain A* over all 8 neighbours (the reference the jump point search is tested against). */
static int64_t astar(Search *s, int32_t start, int32_t goal, double deadline)
{
    const int64_t W = s->stride;
    const int64_t gx = goal % W, gy = goal / W;
    const uint32_t reached = 2 * s->gen, closed = reached + 1;
    const int32_t step[8] = {1, -1, (int32_t)W, (int32_t)-W, (int32_t)(W + 1),
                             (int32_t)(W - 1), (int32_t)(-W + 1), (int32_t)(-W - 1)};
    const int64_t step_x[8] = {1, -1, 0, 0, 1, -1, 1, -1};
    const int64_t step_y[8] = {0, 0, 1, -1, 1, 1, -1, -1};
    const int32_t side_a[4] = {1, -1, 1, -1};
    const int32_t side_b[4] = {(int32_t)W, (int32_t)W, (int32_t)-W, (int32_t)-W};
    const uint8_t *fr = s->free;
    if (!open_start(s, start, gx, gy, reached))
        return -2;
    Item it;
    while (pop_open(s, closed, &it)) {
        const int32_t u = it.node;
        if (u == goal)
            return trace(s, goal);
        if ((++s->expanded & 1023) == 1 && now_s() > deadline)
            return -1;
        const int64_t ux = u % W, uy = u / W;
        for (int k = 0; k < 8; ++k) {
            const int32_t v = u + step[k];
            if (!fr[v])
                continue;
            if (k >= 4 && !(fr[u + side_a[k - 4]] && fr[u + side_b[k - 4]]))
                continue;
            if (!relax(s, reached, closed, u, v, it.g + (k < 4 ? 1.0f : SQRT2),
                       ux + step_x[k], uy + step_y[k], gx, gy))
                return -2;
        }
    }
    return 0;
}

/* Search from cell (sc, sr) to cell (gc, gr): method 0 = A*, 1 = jump point search. Returns
 * the number of cells of the path (written to lp_search_path, start first; with jump point
 * search only the jump points), 0 when no path exists, -1 when time_limit_s ran out, -2 when
 * memory ran out or a cell is outside the grid or blocked. */
int64_t lp_search_cells(Search *s, int64_t sc, int64_t sr, int64_t gc, int64_t gr,
                        double time_limit_s, int32_t method)
{
    s->expanded = 0;
    if (sc < 0 || sr < 0 || gc < 0 || gr < 0 || sc >= s->cols || gc >= s->cols
        || sr >= s->rows || gr >= s->rows)
        return -2;
    const int64_t W = s->stride;
    const int32_t start = (int32_t)((sr + 1) * W + sc + 1);
    const int32_t goal = (int32_t)((gr + 1) * W + gc + 1);
    if (!s->free[start] || !s->free[goal])
        return -2;
    if (s->gen >= 0x7FFFFFFEu) {
        for (int64_t i = 0; i < s->size; ++i)
            s->node[i].stamp = 0;
        s->gen = 1;
    }
    const double deadline = now_s() + time_limit_s;
    const int64_t n = method == 1 ? jps(s, start, goal, deadline)
                                  : astar(s, start, goal, deadline);
    s->gen++;
    return n;
}

static inline int cell_blocked(const Search *s, int64_t cx, int64_t cy)
{
    if (cx < 0 || cy < 0 || cx >= s->cols || cy >= s->rows)
        return 1;
    return !s->free[(cy + 1) * s->stride + cx + 1];
}

/* Whether any of the four cells around grid corner (x, y) is blocked or outside. */
static inline int corner_blocked(const Search *s, int64_t x, int64_t y)
{
    return cell_blocked(s, x - 1, y - 1) || cell_blocked(s, x, y - 1)
        || cell_blocked(s, x - 1, y) || cell_blocked(s, x, y);
}

/* Whether a cell within TOL of point (x, y) (cell coordinates) is blocked or outside. */
static int point_blocked(const Search *s, double x, double y)
{
    if (!(0.0 <= x && x <= (double)s->cols && 0.0 <= y && y <= (double)s->rows))
        return 1;
    const int64_t x_lo = (int64_t)floor(x - TOL), x_hi = (int64_t)floor(x + TOL);
    const int64_t y_lo = (int64_t)floor(y - TOL), y_hi = (int64_t)floor(y + TOL);
    for (int64_t iy = y_lo; iy <= y_hi; ++iy)
        for (int64_t ix = x_lo; ix <= x_hi; ++ix)
            if (cell_blocked(s, ix, iy))
                return 1;
    return 0;
}

/* Conservative segment check (cell coordinates): walks the cells the segment crosses
 * (Amanatides-Woo) and, where a crossing passes within TOL of a grid corner, the four cells
 * around it. */
int lp_search_segment_blocked(const Search *s, double x0, double y0, double x1, double y1)
{
    if (point_blocked(s, x0, y0) || point_blocked(s, x1, y1))
        return 1;
    const double dx = x1 - x0, dy = y1 - y0;
    int64_t ix = (int64_t)floor(x0), iy = (int64_t)floor(y0);
    const int64_t sx = dx > 0 ? 1 : (dx < 0 ? -1 : 0), sy = dy > 0 ? 1 : (dy < 0 ? -1 : 0);
    const double tdx = sx ? fabs(1.0 / dx) : INFINITY, tdy = sy ? fabs(1.0 / dy) : INFINITY;
    double tx = sx > 0 ? ((double)(ix + 1) - x0) / dx : (sx < 0 ? ((double)ix - x0) / dx
                                                             : INFINITY);
    double ty = sy > 0 ? ((double)(iy + 1) - y0) / dy : (sy < 0 ? ((double)iy - y0) / dy
                                                             : INFINITY);
    for (;;) {
        if (tx <= ty) {
            if (tx > 1.0)
                break;
            const int64_t line = sx > 0 ? ix + 1 : ix;
            const double y = y0 + tx * dy, ry = nearbyint(y);
            if (fabs(y - ry) <= TOL && corner_blocked(s, line, (int64_t)ry))
                return 1;
            ix += sx;
            tx += tdx;
        } else {
            if (ty > 1.0)
                break;
            const int64_t line = sy > 0 ? iy + 1 : iy;
            const double x = x0 + ty * dx, rx = nearbyint(x);
            if (fabs(x - rx) <= TOL && corner_blocked(s, (int64_t)rx, line))
                return 1;
            iy += sy;
            ty += tdy;
        }
        if (cell_blocked(s, ix, iy))
            return 1;
    }
    return 0;
}

/* String pulling of the polyline pts[n * 2] (cell coordinates, free segment by segment):
 * from each kept point, go on to the next point while the straight segment to it is free
 * (first to the point after next, then further). Writes the kept indices to keep and returns
 * their number (the first and the last point are always kept). */
int64_t lp_search_pull(const Search *s, int64_t n, const double *pts, int64_t *keep)
{
    if (n <= 0)
        return 0;
    int64_t m = 0, i = 0;
    keep[m++] = 0;
    while (i < n - 1) {
        int64_t j = i + 1;
        while (j + 1 < n && !lp_search_segment_blocked(s, pts[2 * i], pts[2 * i + 1],
                                                      pts[2 * (j + 1)], pts[2 * (j + 1) + 1]))
            ++j;
        keep[m++] = j;
        i = j;
    }
    return m;
}

/* Bool blocked[i] for the segments starts[i] -> ends[i] ([n, 2], cell coordinates). */
void lp_search_segments_blocked(const Search *s, int64_t n, const double *starts,
                                const double *ends, uint8_t *blocked)
{
    for (int64_t i = 0; i < n; ++i)
        blocked[i] = (uint8_t)lp_search_segment_blocked(s, starts[2 * i], starts[2 * i + 1],
                                                        ends[2 * i], ends[2 * i + 1]);
}

/* The planner's search for one query between points (sx, sy) and (gx, gy) (cell coordinates,
 * in free cells): lp_search_cells between their cells, then the polyline start -> the centres
 * of the path's cells where it turns -> goal, string-pulled (lp_search_pull). Returns the
 * number of points (written to lp_search_points, start first, goal last), or
 * lp_search_cells' 0, -1 or -2. */
int64_t lp_search_plan(Search *s, double sx, double sy, double gx, double gy,
                       double time_limit_s, int32_t method)
{
    const int64_t n = lp_search_cells(s, (int64_t)floor(sx), (int64_t)floor(sy),
                                      (int64_t)floor(gx), (int64_t)floor(gy), time_limit_s,
                                      method);
    if (n <= 0)
        return n;
    if (n + 2 > s->points_cap) {
        double *grown = realloc(s->points, (size_t)(n + 2) * 2 * sizeof(double));
        if (!grown)
            return -2;
        s->points = grown;
        s->points_cap = n + 2;
    }
    double *p = s->points;
    const int64_t W = s->stride;
    int64_t m = 0;
    p[2 * m] = sx; p[2 * m + 1] = sy; ++m;
    for (int64_t i = 0; i < n; ++i) {
        if (i > 0 && i < n - 1
            && s->path[i] - s->path[i - 1] == s->path[i + 1] - s->path[i])
            continue;                                   /* no turn at this cell */
        p[2 * m] = (double)(s->path[i] % W - 1) + 0.5;
        p[2 * m + 1] = (double)(s->path[i] / W - 1) + 0.5;
        ++m;
    }
    p[2 * m] = gx; p[2 * m + 1] = gy; ++m;
    /* Pull in place: the kept points move to the front (a kept index is never below its
     * position, and the points still to be read lie beyond it). */
    int64_t w = 1, i = 0;
    while (i < m - 1) {
        int64_t j = i + 1;
        while (j + 1 < m && !lp_search_segment_blocked(s, p[2 * i], p[2 * i + 1],
                                                      p[2 * (j + 1)], p[2 * (j + 1) + 1]))
            ++j;
        p[2 * w] = p[2 * j];
        p[2 * w + 1] = p[2 * j + 1];
        ++w;
        i = j;
    }
    return w;
}

/* lp_search_plan for n queries (points [n, 2] each, cell coordinates): the pulled points of
 * query i are appended to out (grown as needed; lp_search_batch_points) and counts[i] is
 * their number, or lp_search_plan's 0 / -1 for no path / out of time; expanded[i] the cells
 * expanded. Each query has its own time_limit_s. Returns the total number of points, or -2
 * when memory ran out. */
int64_t lp_search_plan_many(Search *s, int64_t n, const double *starts, const double *goals,
                            double time_limit_s, int32_t method, int64_t *counts,
                            int64_t *expanded)
{
    int64_t total = 0;
    for (int64_t i = 0; i < n; ++i) {
        const int64_t m = lp_search_plan(s, starts[2 * i], starts[2 * i + 1], goals[2 * i],
                                         goals[2 * i + 1], time_limit_s, method);
        expanded[i] = s->expanded;
        counts[i] = m;
        if (m == -2)
            return -2;
        if (m <= 0)
            continue;
        if (total + m > s->batch_cap) {
            int64_t cap = s->batch_cap ? s->batch_cap : 1024;
            while (cap < total + m)
                cap *= 2;
            double *grown = realloc(s->batch, (size_t)cap * 2 * sizeof(double));
            if (!grown)
                return -2;
            s->batch = grown;
            s->batch_cap = cap;
        }
        memcpy(s->batch + 2 * total, s->points, (size_t)m * 2 * sizeof(double));
        total += m;
    }
    return total;
}

const double *lp_search_batch_points(const Search *s) { return s->batch; }
