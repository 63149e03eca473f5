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

typedef struct {
    int32_t hidden;          /* H */
    int32_t path_hidden;     /* Hp */
    int32_t layers;
    int32_t hypotheses;      /* K */
    int32_t residual;        /* next node = previous node + output */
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
} Net;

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
matvec_tile(const float *restrict w, int n_in, int stride, const float *restrict xt,
            const float *restrict init, int init_stride, float *restrict out,
            int out_stride, int jc, const int nr, const int nc)
{
    chunk_t acc[ROWS][8];
    for (int r = 0; r < nr; ++r)
        for (int c = 0; c < nc; ++c)
            memcpy(&acc[r][c], init + (size_t)r * init_stride + jc + c * CHUNK, sizeof(chunk_t));
    const float *w0 = w + (size_t)(jc / CHUNK) * n_in * CHUNK;   /* packed, see below */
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
        matvec_tile(w, n_in, stride, xt, init, init_stride, out, out_stride, jc, nr, nc);
    for (; jc < stride; jc += CHUNK)
        matvec_tile(w, n_in, stride, xt, init, init_stride, out, out_stride, jc, nr, 1);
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

/* Recall B queries.
 *
 * gate_const: [B or 1, gate_stride] (gc_stride = gate_stride or 0); starts, goals: [B, 2];
 * active: [B] (0: already at the goal, not run). Writes nodes [B, max_steps, 2] (NaN after a
 * query's last step), steps [B] (max_steps unless reached), reached [B].
 * Returns 0, or -1 when scratch memory cannot be allocated, -2 for a bad configuration.
 */
int lp_recall(const Net *net, int64_t batch, const float *gate_const, int64_t gc_stride,
              const float *starts, const float *goals, const uint8_t *active,
              int32_t max_steps, float threshold_sq, double *nodes, int64_t *steps,
              uint8_t *reached)
{
    const int h = net->hidden, hp = net->path_hidden, layers = net->layers;
    const int gs = net->gate_stride, k_hyp = net->hypotheses;
    const int hs = (net->head_width + CHUNK - 1) / CHUNK * CHUNK;   /* head stride */
    if (layers < 1 || layers > MAX_LAYERS || gs < 4 * h || gs % CHUNK != 0)
        return -2;
    const int in0 = hp + h, in_n = 2 * h;       /* per-row input buffer widths */
    const int buf_w = in0 > in_n ? in0 : in_n;
    float *mem = malloc(sizeof(float) * (size_t)ROWS *
                        ((size_t)layers * (buf_w + h) + 2 * (size_t)gs + buf_w + hp + hs + 8));
    if (!mem)
        return -1;
    float *bufs = mem;                                     /* [layers][ROWS][buf_w] */
    float *cells = bufs + (size_t)layers * ROWS * buf_w;   /* [layers][ROWS][h] */
    float *gates = cells + (size_t)layers * ROWS * h;      /* [ROWS][gs] */
    float *goal_part = gates + (size_t)ROWS * gs;          /* [ROWS][hp] */
    float *head = goal_part + (size_t)ROWS * hp;           /* [ROWS][hs] */
    float *prev = head + (size_t)ROWS * hs;                /* [ROWS][2] */
    float *goal = prev + 2 * ROWS;                         /* [ROWS][2] */
    float *gc = goal + 2 * ROWS;                           /* [ROWS][gs] */
    float *xt = gc + (size_t)ROWS * gs;                    /* [buf_w][ROWS] */

    for (int64_t i = 0; i < batch * max_steps * 2; ++i)
        nodes[i] = NAN;
    for (int64_t lo = 0; lo < batch; lo += ROWS) {
        const int nr = (int)(batch - lo < ROWS ? batch - lo : ROWS);
        int live[ROWS] = {0};
        int n_live = 0;
        memset(mem, 0, sizeof(float) * (size_t)layers * ROWS * (buf_w + h));
        for (int r = 0; r < nr; ++r) {
            const int64_t q = lo + r;
            steps[q] = active[q] ? max_steps : 0;
            reached[q] = !active[q];
            live[r] = active[q];
            n_live += live[r];
            prev[2 * r] = starts[2 * q];
            prev[2 * r + 1] = starts[2 * q + 1];
            goal[2 * r] = goals[2 * q];
            goal[2 * r + 1] = goals[2 * q + 1];
            for (int j = 0; j < hp; ++j) {
                float z = net->path_b ? net->path_b[j] : 0.0f;
                z += goal[2 * r] * net->path_goal_t[j];
                goal_part[r * hp + j] = z + goal[2 * r + 1] * net->path_goal_t[hp + j];
            }
        }
        for (int r = 0; r < ROWS; ++r) {   /* this block's constant gate inputs */
            if (r < nr)
                memcpy(gc + (size_t)r * gs, gate_const + (lo + r) * gc_stride,
                       sizeof(float) * gs);
            else
                memset(gc + (size_t)r * gs, 0, sizeof(float) * gs);
        }
        for (int k = 0; k < max_steps && n_live > 0; ++k) {
            for (int r = 0; r < nr; ++r) {   /* path branch into layer 0's input slot */
                float *z = bufs + (size_t)r * buf_w;
                for (int j = 0; j < hp; ++j) {
                    const float v = goal_part[r * hp + j] + prev[2 * r] * net->path_prev_t[j];
                    z[j] = v + prev[2 * r + 1] * net->path_prev_t[hp + j];
                }
                branch_act(z, hp, net->act);
            }
            for (int l = 0; l < layers; ++l) {
                float *buf = bufs + (size_t)l * ROWS * buf_w;
                float *c = cells + (size_t)l * ROWS * h;
                const int n_in = (l == 0 ? hp : h) + h;
                if (l == 0)
                    block_matvec(net->fused_t[0], n_in, gs, buf, buf_w, gc, gs, gates, gs, nr, xt);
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
             * layer's input: hp wide for layer 0, h above). */
            const int last_slot = layers == 1 ? hp : h;
            const float *last = bufs + (size_t)(layers - 1) * ROWS * buf_w + last_slot;
            block_matvec(net->head_t, h, hs, last, buf_w, net->head_b, 0, head, hs, nr, xt);
            for (int r = 0; r < nr; ++r) {
                const float *o = head + (size_t)r * hs;
                int best = 0;
                for (int j = 1; j < k_hyp; ++j)   /* first maximum, as numpy's argmax */
                    if (o[2 * k_hyp + j] > o[2 * k_hyp + best])
                        best = j;
                float nx = o[2 * best], ny = o[2 * best + 1];
                if (net->residual) {
                    nx += prev[2 * r];
                    ny += prev[2 * r + 1];
                }
                prev[2 * r] = nx;
                prev[2 * r + 1] = ny;
                if (!live[r])
                    continue;
                const int64_t q = lo + r;
                nodes[(q * max_steps + k) * 2] = nx;
                nodes[(q * max_steps + k) * 2 + 1] = ny;
                const float dx = nx - goal[2 * r], dy = ny - goal[2 * r + 1];
                if (dx * dx + dy * dy <= threshold_sq) {
                    steps[q] = k + 1;
                    reached[q] = 1;
                    live[r] = 0;
                    --n_live;
                }
            }
        }
    }
    free(mem);
    return 0;
}
