/* The path LSTM's recall loop in C (float32), for lstm_planner_core.native_recall.
 *
 * Computes what lstm_planner_core.recall._Engine.run computes, with the same prepared weights
 * (gate rows permuted to i, f, o, g; sigmoid rows pre-scaled by 0.5; [W_ih | W_hh] fused and
 * transposed), the whole step loop of every query in one call.
 *
 * Determinism: every query is computed by the same sequence of float operations whatever the
 * batch size and the query's position in it (queries are processed in blocks of ROWS rows,
 * each row by the same code over the same index order; where the compiler contracts a
 * multiply-add into an FMA it does so in that code for every row), so a batch gives bit for
 * bit the paths of its queries one by one. tanh is a rational approximation (absolute error
 * 4e-7) so that the element-wise loops vectorise; no libm call is made per element.
 */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#define MAX_LAYERS 8
#define ROWS 16      /* queries per block: they share each weight load */
#define CHUNK 16     /* gate outputs per accumulator chunk; gate widths are padded to it */

enum { ACT_TANH = 0, ACT_RELU = 1, ACT_SIGMOID = 2, ACT_LINEAR = 3 };
/* Where a step starts (networks.PathLSTMConfig.output_mode): the origin, the previous node,
 * the centre of the previous node's cell (networks.cell_centres). */
enum { OUT_ABSOLUTE = 0, OUT_RESIDUAL = 1, OUT_CELL = 2 };

typedef struct {
    int32_t hidden;          /* H */
    int32_t path_hidden;     /* Hp */
    int32_t layers;
    int32_t hypotheses;      /* K */
    int32_t output_mode;     /* OUT_*: what the output is added to */
    int32_t act;             /* ACT_* of the path branch */
    int32_t gate_stride;     /* padded 4H: row length of fused_t, bias, gate_const */
    int32_t head_width;      /* 2 (K = 1) or 3K */
    const float *path_prev_t;   /* [2, Hp] */
    const float *path_goal_t;   /* [2, Hp] */
    const float *path_b;        /* [Hp] or NULL */
    const float *fused_t[MAX_LAYERS];   /* [in_l + H, gate_stride], packed: block_matvec */
    const float *bias[MAX_LAYERS];      /* [gate_stride]; layer 0's is in gate_const */
    const float *head_t;        /* [H, head stride], packed as fused_t; the head stride is
                                 * head_width rounded up to CHUNK */
    const float *head_b;        /* [head stride] (zeros where the head has no bias) */
    int32_t patch_size;         /* P of the local view (0: none) */
    int32_t patch_hidden;       /* Hq */
    int32_t patch_stride;       /* Hq rounded up to CHUNK */
    const float *patch_t;       /* [P * P (+ 2), patch_stride], packed as fused_t */
    const float *patch_b;       /* [patch_stride] (zeros where the branch has no bias) */
    int32_t patch_offset;       /* the branch also reads the node's offset in its cell */
} Net;

/* A call's queries: per query its map's constant gate input and image, start and goal. */
typedef struct {
    const float *gate_const;    /* [B or 1, gate_stride] */
    int64_t gc_stride;          /* gate_stride, or 0: one row for all */
    const float *starts;        /* [B, 2] */
    const float *goals;         /* [B, 2] */
    const float *images;        /* [M, N, N] (the local view's input) or NULL */
    const int64_t *image_index; /* [B] image of each query */
    int32_t image_size;         /* N */
} Queries;

static inline float tanh_fast(float x)
{
    /* Rational minimax approximation x P(x^2) / Q(x^2) on [-7.9053, 7.9053] (outside,
     * tanh rounds to +-1 in float32); max abs error 4e-7. Only +, *, /: it vectorises. */
    const float lim = 7.90531110763549805f;
    const float c = x < -lim ? -lim : (x > lim ? lim : x);
    const float x2 = c * c;
    float p = -2.76076847742355e-16f;
    p = p * x2 + 2.00018790482477e-13f;
    p = p * x2 + -8.60467152213735e-11f;
    p = p * x2 + 5.12229709037114e-08f;
    p = p * x2 + 1.48572235717979e-05f;
    p = p * x2 + 6.37261928875436e-04f;
    p = p * x2 + 4.89352455891786e-03f;
    p = p * c;
    float q = 1.19825839466702e-06f;
    q = q * x2 + 1.18534705686654e-04f;
    q = q * x2 + 2.26843463243900e-03f;
    q = q * x2 + 4.89352518554385e-03f;
    return p / q;
}

static void tanh_inplace(float *v, int n)
{
    for (int j = 0; j < n; ++j)
        v[j] = tanh_fast(v[j]);
}

/* out[r][:] = init[r][:] + x[r][:n_in] @ W[n_in, stride] for rows r < nr, W packed by
 * column chunks, w = [stride / CHUNK][n_in][CHUNK] (each chunk's column strip contiguous, so
 * the weights stream from cache in order). Written with
 * GCC/clang vector extensions: CHUNK outputs per register-held accumulator, each weight chunk
 * loaded once for all rows of the block, nc chunks at a time so that enough independent FMA
 * chains are in flight. Every output is the same chain over k = 0, 1, ... whatever nr and
 * nc, so each row's arithmetic does not depend on the block it is computed in. */
typedef float chunk_t __attribute__((vector_size(CHUNK * sizeof(float))));

static inline __attribute__((always_inline)) void
matvec_tile(const float *restrict w, int n_in, const float *restrict xt,
            const float *restrict init, int init_stride, float *restrict out,
            int out_stride, int jc, const int nr, const int nc)
{
    chunk_t acc[ROWS][8];
    for (int r = 0; r < nr; ++r)
        for (int c = 0; c < nc; ++c)
            memcpy(&acc[r][c], init + (size_t)r * init_stride + jc + c * CHUNK, sizeof(chunk_t));
    const float *w0 = w + (size_t)(jc / CHUNK) * n_in * CHUNK;   /* packed, see above */
    for (int k = 0; k < n_in; ++k) {
        for (int c = 0; c < nc; ++c) {
            chunk_t wc;
            memcpy(&wc, w0 + ((size_t)c * n_in + k) * CHUNK, sizeof wc);
            for (int r = 0; r < nr; ++r)
                acc[r][c] += wc * xt[k * ROWS + r];
        }
    }
    for (int r = 0; r < nr; ++r)
        for (int c = 0; c < nc; ++c)
            memcpy(out + (size_t)r * out_stride + jc + c * CHUNK, &acc[r][c], sizeof(chunk_t));
}

static inline __attribute__((always_inline)) void
block_matvec_rows(const float *restrict w, int n_in, int stride, const float *restrict xt,
                  const float *restrict init, int init_stride, float *restrict out,
                  int out_stride, const int nr, const int nc)
{
    int jc = 0;
    for (; jc + nc * CHUNK <= stride; jc += nc * CHUNK)
        matvec_tile(w, n_in, xt, init, init_stride, out, out_stride, jc, nr, nc);
    for (; jc < stride; jc += CHUNK)
        matvec_tile(w, n_in, xt, init, init_stride, out, out_stride, jc, nr, 1);
}

#define MATVEC_CASE(n, c) \
    case n: \
        block_matvec_rows(w, n_in, stride, xt, init, init_stride, out, out_stride, n, c); \
        break;

/* xt: scratch [n_in][ROWS], x transposed (one base pointer for all rows' inputs). */
static void block_matvec(const float *restrict w, int n_in, int stride,
                         const float *restrict x, int x_stride, const float *restrict init,
                         int init_stride, float *restrict out, int out_stride, int nr,
                         float *restrict xt)
{
    for (int r = 0; r < nr; ++r)
        for (int k = 0; k < n_in; ++k)
            xt[k * ROWS + r] = x[r * x_stride + k];
    switch (nr) {
        MATVEC_CASE(1, 6) MATVEC_CASE(2, 3) MATVEC_CASE(3, 2) MATVEC_CASE(4, 2)
        MATVEC_CASE(5, 1) MATVEC_CASE(6, 1) MATVEC_CASE(7, 1) MATVEC_CASE(8, 1)
        MATVEC_CASE(9, 1) MATVEC_CASE(10, 1) MATVEC_CASE(11, 1) MATVEC_CASE(12, 1)
        MATVEC_CASE(13, 1) MATVEC_CASE(14, 1) MATVEC_CASE(15, 1) MATVEC_CASE(16, 1)
    default:
        break;
    }
}

static void branch_act(float *v, int n, int act)
{
    switch (act) {
    case ACT_TANH:
        tanh_inplace(v, n);
        break;
    case ACT_RELU:
        for (int j = 0; j < n; ++j)
            v[j] = v[j] > 0.0f ? v[j] : 0.0f;
        break;
    case ACT_SIGMOID:
        for (int j = 0; j < n; ++j)
            v[j] = 0.5f * tanh_fast(0.5f * v[j]) + 0.5f;
        break;
    default:
        break;
    }
}

/* Per-block scratch and the query each of its ROWS rows (slots) is recalling. */
typedef struct {
    int buf_w, hp, h, gs, layers;
    float *bufs;        /* [layers][ROWS][buf_w]: each layer's input, then its hidden state */
    float *cells;       /* [layers][ROWS][h] */
    float *gc;          /* [ROWS][gs]: constant first-layer gate input */
    float *goal_part;   /* [ROWS][hp]: goal part of the path branch (+ its bias) */
    float *prev;        /* [ROWS][2] */
    float *goal;        /* [ROWS][2] */
    const float *image[ROWS];   /* each slot's map image (local view), or NULL */
    int64_t query[ROWS];
    int step[ROWS];
} Block;

/* Start query q in slot r: zero state, its constant inputs. */
static void slot_load(Block *b, const Net *net, int r, int64_t q, const Queries *in)
{
    const float *starts = in->starts, *goals = in->goals;
    for (int l = 0; l < b->layers; ++l) {
        memset(b->bufs + ((size_t)l * ROWS + r) * b->buf_w, 0, sizeof(float) * b->buf_w);
        memset(b->cells + ((size_t)l * ROWS + r) * b->h, 0, sizeof(float) * b->h);
    }
    memcpy(b->gc + (size_t)r * b->gs, in->gate_const + q * in->gc_stride,
           sizeof(float) * b->gs);
    b->image[r] = in->images ? in->images + (size_t)in->image_index[q] * in->image_size *
                                                in->image_size
                             : NULL;
    b->prev[2 * r] = starts[2 * q];
    b->prev[2 * r + 1] = starts[2 * q + 1];
    b->goal[2 * r] = goals[2 * q];
    b->goal[2 * r + 1] = goals[2 * q + 1];
    for (int j = 0; j < b->hp; ++j) {
        float z = net->path_b ? net->path_b[j] : 0.0f;
        z += b->goal[2 * r] * net->path_goal_t[j];
        b->goal_part[r * b->hp + j] = z + b->goal[2 * r + 1] * net->path_goal_t[b->hp + j];
    }
    b->query[r] = q;
    b->step[r] = 0;
}

/* The next query to run: queries already at their goal are finished on the way (0 steps,
 * reached); returns -1 when none is left. */
static int64_t take_next(int64_t *next, int64_t batch, const uint8_t *active,
                         int32_t max_steps, int64_t *steps, uint8_t *reached)
{
    for (; *next < batch; ++*next) {
        const int64_t q = *next;
        steps[q] = active[q] ? max_steps : 0;
        reached[q] = !active[q];
        if (active[q])
            return (*next)++;
    }
    return -1;
}

/* Move slot src's whole state to slot dst. */
static void slot_move(Block *b, int dst, int src)
{
    for (int l = 0; l < b->layers; ++l) {
        memcpy(b->bufs + ((size_t)l * ROWS + dst) * b->buf_w,
               b->bufs + ((size_t)l * ROWS + src) * b->buf_w, sizeof(float) * b->buf_w);
        memcpy(b->cells + ((size_t)l * ROWS + dst) * b->h,
               b->cells + ((size_t)l * ROWS + src) * b->h, sizeof(float) * b->h);
    }
    memcpy(b->gc + (size_t)dst * b->gs, b->gc + (size_t)src * b->gs, sizeof(float) * b->gs);
    memcpy(b->goal_part + (size_t)dst * b->hp, b->goal_part + (size_t)src * b->hp,
           sizeof(float) * b->hp);
    memcpy(b->prev + 2 * dst, b->prev + 2 * src, 2 * sizeof(float));
    memcpy(b->goal + 2 * dst, b->goal + 2 * src, 2 * sizeof(float));
    b->image[dst] = b->image[src];
    b->query[dst] = b->query[src];
    b->step[dst] = b->step[src];
}

/* The cell index of a network-frame coordinate (floor((v + 1) * N / 2), the float32
 * operations of networks.local_patches); non-finite or huge values land far outside. */
static inline int64_t cell_of(float v, float half_n)
{
    const float c = floorf((v + 1.0f) * half_n);
    return c > -1e6f && c < 1e6f ? (int64_t)c : -1000000;
}

/* The centre of a coordinate's cell (networks.cell_centres, the same float32 operations). */
static inline float cell_centre(float v, int n)
{
    return (floorf((v + 1.0f) * (0.5f * (float)n)) + 0.5f) * (2.0f / (float)n) - 1.0f;
}

/* The local view of slot r: the P x P cells around its previous node, row-major, outside
 * the image 1 (blocked), into out [P * P], then with `offset` the node's (x, y) from its
 * cell's centre in cells (networks.cell_offsets) into out[P * P], out[P * P + 1]. */
static void gather_patch(const Block *b, int r, int p, int n, int offset, float *restrict out)
{
    const float half_n = 0.5f * (float)n;
    const int64_t cx = cell_of(b->prev[2 * r], half_n), cy = cell_of(b->prev[2 * r + 1], half_n);
    if (offset) {
        for (int d = 0; d < 2; ++d) {
            const float scaled = (b->prev[2 * r + d] + 1.0f) * half_n;
            out[p * p + d] = scaled - floorf(scaled) - 0.5f;
        }
    }
    const float *img = b->image[r];
    const int half = p / 2;
    for (int i = 0; i < p; ++i) {
        const int64_t row = cy - half + i;
        for (int j = 0; j < p; ++j) {
            const int64_t col = cx - half + j;
            out[i * p + j] = row >= 0 && row < n && col >= 0 && col < n
                                 ? img[row * n + col] : 1.0f;
        }
    }
}

/* Recall B queries.
 *
 * in: the queries (see Queries; images are required when net->patch_size > 0); active: [B]
 * (0: already at the goal, not run). Writes nodes [B, max_steps, 2] (NaN after a
 * query's last step), steps [B] (max_steps unless reached), reached [B].
 *
 * The queries stream through one block of ROWS slots: a query that reaches its goal (or
 * max_steps) hands its slot to the next query, and once none is left the live slots are
 * kept contiguous, so a block never computes finished rows (queries of very different
 * lengths cost the sum of their steps, not ROWS times the longest). A row's arithmetic does
 * not depend on its slot or on the other rows, so each query's path is the same in any batch.
 * Returns 0, or -1 when scratch memory cannot be allocated, -2 for a bad configuration.
 */
int lp_recall(const Net *net, int64_t batch, const Queries *in, const uint8_t *active,
              int32_t max_steps, float threshold_sq, double *nodes, int64_t *steps,
              uint8_t *reached)
{
    const int h = net->hidden, hp = net->path_hidden, layers = net->layers;
    const int gs = net->gate_stride, k_hyp = net->hypotheses;
    const int hs = (net->head_width + CHUNK - 1) / CHUNK * CHUNK;   /* head stride */
    const int p = net->patch_size, n = in->image_size;
    const int pp = p ? p * p + (net->patch_offset ? 2 : 0) : 0;   /* the branch's inputs */
    const int hq = p ? net->patch_hidden : 0, ps = p ? net->patch_stride : 0;
    if (layers < 1 || layers > MAX_LAYERS || gs < 4 * h || gs % CHUNK != 0 ||
        (p && (!in->images || !in->image_index || n < 1 || ps < hq || ps % CHUNK != 0)))
        return -2;
    const int in0 = hp + hq + h, in_n = 2 * h;  /* per-row input buffer widths */
    const int buf_w = in0 > in_n ? in0 : in_n;
    const int xt_rows = buf_w > pp ? buf_w : pp;
    float *mem = malloc(sizeof(float) * (size_t)ROWS *
                        ((size_t)layers * (buf_w + h) + 2 * (size_t)gs + xt_rows + hp + hs +
                         pp + ps + 8));
    if (!mem)
        return -1;
    Block blk = {.buf_w = buf_w, .hp = hp, .h = h, .gs = gs, .layers = layers};
    blk.bufs = mem;
    blk.cells = blk.bufs + (size_t)layers * ROWS * buf_w;
    float *gates = blk.cells + (size_t)layers * ROWS * h;  /* [ROWS][gs] */
    blk.goal_part = gates + (size_t)ROWS * gs;
    float *head = blk.goal_part + (size_t)ROWS * hp;       /* [ROWS][hs] */
    blk.prev = head + (size_t)ROWS * hs;
    blk.goal = blk.prev + 2 * ROWS;
    blk.gc = blk.goal + 2 * ROWS;
    float *xt = blk.gc + (size_t)ROWS * gs;                /* [xt_rows][ROWS] */
    float *patch = xt + (size_t)ROWS * xt_rows;            /* [ROWS][pp] */
    float *patch_out = patch + (size_t)ROWS * pp;          /* [ROWS][ps] */
    float *const bufs = blk.bufs, *const cells = blk.cells;
    float *const prev = blk.prev, *const goal = blk.goal, *const goal_part = blk.goal_part;

    for (int64_t i = 0; i < batch * max_steps * 2; ++i)
        nodes[i] = NAN;
    int64_t next = 0;   /* the next query to start */
    int nr = 0;         /* live slots: 0 .. nr - 1 */
    for (;;) {
        while (nr < ROWS) {   /* fill the free slots */
            const int64_t q = take_next(&next, batch, active, max_steps, steps, reached);
            if (q < 0)
                break;
            slot_load(&blk, net, nr++, q, in);
        }
        if (nr == 0)
            break;
        for (int r = 0; r < nr; ++r) {   /* path branch into layer 0's input slot */
            float *z = bufs + (size_t)r * buf_w;
            for (int j = 0; j < hp; ++j) {
                const float v = goal_part[r * hp + j] + prev[2 * r] * net->path_prev_t[j];
                z[j] = v + prev[2 * r + 1] * net->path_prev_t[hp + j];
            }
            branch_act(z, hp, net->act);
        }
        if (p) {   /* the local view's branch, after the path branch in layer 0's input */
            for (int r = 0; r < nr; ++r)
                gather_patch(&blk, r, p, n, net->patch_offset, patch + (size_t)r * pp);
            block_matvec(net->patch_t, pp, ps, patch, pp, net->patch_b, 0, patch_out, ps, nr,
                         xt);
            for (int r = 0; r < nr; ++r) {
                float *z = bufs + (size_t)r * buf_w + hp;
                memcpy(z, patch_out + (size_t)r * ps, sizeof(float) * hq);
                branch_act(z, hq, net->act);
            }
        }
        for (int l = 0; l < layers; ++l) {
            float *buf = bufs + (size_t)l * ROWS * buf_w;
            float *c = cells + (size_t)l * ROWS * h;
            const int n_in = (l == 0 ? hp + hq : h) + h;
            if (l == 0)
                block_matvec(net->fused_t[0], n_in, gs, buf, buf_w, blk.gc, gs, gates, gs, nr,
                             xt);
            else
                block_matvec(net->fused_t[l], n_in, gs, buf, buf_w, net->bias[l], 0,
                             gates, gs, nr, xt);
            for (int r = 0; r < nr; ++r) {
                float *g = gates + (size_t)r * gs;
                float *cr = c + (size_t)r * h;
                float *slot = buf + (size_t)r * buf_w + (n_in - h);
                tanh_inplace(g, 4 * h);
                for (int j = 0; j < h; ++j) {
                    const float s_in = 0.5f * g[j] + 0.5f;
                    const float s_forget = 0.5f * g[h + j] + 0.5f;
                    const float s_out = 0.5f * g[2 * h + j] + 0.5f;
                    cr[j] = cr[j] * s_forget + s_in * g[3 * h + j];
                    slot[j] = s_out * tanh_fast(cr[j]);
                }
                if (l + 1 < layers)
                    memcpy(bufs + ((size_t)(l + 1) * ROWS + r) * buf_w, slot,
                           sizeof(float) * h);
            }
        }
        /* The head reads the last layer's hidden state (its recurrent slot, after the
         * layer's input: hp + hq wide for layer 0, h above). */
        const int last_slot = layers == 1 ? hp + hq : h;
        const float *last = bufs + (size_t)(layers - 1) * ROWS * buf_w + last_slot;
        block_matvec(net->head_t, h, hs, last, buf_w, net->head_b, 0, head, hs, nr, xt);
        int done[ROWS] = {0};
        for (int r = 0; r < nr; ++r) {
            const float *o = head + (size_t)r * hs;
            int best = 0;
            for (int j = 1; j < k_hyp; ++j)   /* first maximum, as numpy's argmax */
                if (o[2 * k_hyp + j] > o[2 * k_hyp + best])
                    best = j;
            float nx = o[2 * best], ny = o[2 * best + 1];
            if (net->output_mode == OUT_RESIDUAL) {
                nx += prev[2 * r];
                ny += prev[2 * r + 1];
            } else if (net->output_mode == OUT_CELL) {
                nx += cell_centre(prev[2 * r], n);
                ny += cell_centre(prev[2 * r + 1], n);
            }
            prev[2 * r] = nx;
            prev[2 * r + 1] = ny;
            const int64_t q = blk.query[r];
            const int k = blk.step[r]++;
            nodes[(q * max_steps + k) * 2] = nx;
            nodes[(q * max_steps + k) * 2 + 1] = ny;
            const float dx = nx - goal[2 * r], dy = ny - goal[2 * r + 1];
            if (dx * dx + dy * dy <= threshold_sq) {
                steps[q] = k + 1;
                reached[q] = 1;
                done[r] = 1;
            } else if (k + 1 == max_steps) {
                done[r] = 1;
            }
        }
        /* Finished slots, last first: the next query takes the slot, or the last live slot
         * moves into it (slots above r are live by then). */
        for (int r = nr - 1; r >= 0; --r) {
            if (!done[r])
                continue;
            const int64_t q = take_next(&next, batch, active, max_steps, steps, reached);
            if (q >= 0) {
                slot_load(&blk, net, r, q, in);
            } else {
                if (r != nr - 1)
                    slot_move(&blk, r, nr - 1);
                --nr;
            }
        }
    }
    free(mem);
    return 0;
}
