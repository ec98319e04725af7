/* The stacked LSTM's recurrence through time for K members at once.
 *
 * Layout (member-major, as in batched.py): zx, gates, dz (K, T, B, 4U); cells, hs, d_hs
 * (K, T, B, U); len (K, B) the steps of each row. Gate order i, f, g, o, as nn.LSTM.
 * Rows are independent through time (they share only the read-only weights), so each row
 * stops at its own length: steps past it are written as zeros, which is what they contribute
 * to the masked loss and to every gradient. That skips the padding that a batch of K x B
 * episodes padded to its longest one carries (0.38 of the steps on the §4.2.5 data), and one
 * C loop replaces a dozen kernel launches and some thirty tensor views per step.
 *
 * exp, sigmoid and tanh are written out so that the compiler vectorises the gate loops; they
 * are accurate to a few units in the last place (tests compare with nn.LSTM).
 */
#include <stdint.h>
#include <string.h>

static inline float np_exp(float x)
{
    /* Cephes' expf: x = n ln2 + r, |r| <= ln2 / 2, e^r by a degree-7 polynomial; written
       without branches so that the loops around it vectorise */
    x = x < -87.0f ? -87.0f : x;
    x = x > 88.0f ? 88.0f : x;
    const float fn = __builtin_floorf(x * 1.44269504088896341f + 0.5f);
    float r = x - fn * 0.693359375f;
    r = r + fn * 2.12194440e-4f;
    float p = 1.9875691500e-4f;
    p = p * r + 1.3981999507e-3f;
    p = p * r + 8.3334519073e-3f;
    p = p * r + 4.1665795894e-2f;
    p = p * r + 1.6666665459e-1f;
    p = p * r + 5.0000001201e-1f;
    p = p * (r * r) + r + 1.0f;
    union {
        int32_t i;
        float f;
    } scale = {.i = ((int32_t)fn + 127) << 23};
    return p * scale.f;
}

static inline float np_sigmoid(float x) { return 1.0f / (1.0f + np_exp(-x)); }

static inline float np_tanh(float x)
{
    /* near 0 the odd Taylor series (to x^9, error < 1e-8 relative below 0.25), else
       1 - 2 / (1 + e^2x), which keeps the absolute error at a few 1e-8 */
    float x2 = x * x;
    float series = x * (1.0f + x2 * (-1.0f / 3.0f + x2 * (2.0f / 15.0f + x2 * (-17.0f / 315.0f
                   + x2 * (62.0f / 2835.0f)))));
    float formula = 1.0f - 2.0f / (1.0f + np_exp(2.0f * x));
    return x2 < 0.0625f ? series : formula;
}

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

/* y[r] (m) += x[r] (n) times w (n, m), row-major, for R <= 4 rows at once: each load of w
 * serves every row (with AVX-512 the four rows' sums of a block of 16 stay in registers). */
static void np_matmul(int R, int n, int m, const float *const *x, const float *restrict w,
                      float *const *y)
{
#if defined(__AVX512F__)
    for (int o0 = 0; o0 < m; o0 += 16) {
        const __mmask16 mk = m - o0 >= 16 ? (__mmask16)0xFFFF : (__mmask16)((1u << (m - o0)) - 1);
        __m512 acc[4];
        for (int r = 0; r < R; r++)
            acc[r] = _mm512_maskz_loadu_ps(mk, y[r] + o0);
        for (int j = 0; j < n; j++) {
            const __m512 wj = _mm512_maskz_loadu_ps(mk, w + (size_t)j * m + o0);
            for (int r = 0; r < R; r++)
                acc[r] = _mm512_fmadd_ps(_mm512_set1_ps(x[r][j]), wj, acc[r]);
        }
        for (int r = 0; r < R; r++)
            _mm512_mask_storeu_ps(y[r] + o0, mk, acc[r]);
    }
#else
    for (int r = 0; r < R; r++) {
        float *restrict yr = y[r];
        for (int j = 0; j < n; j++) {
            const float xj = x[r][j];
            const float *restrict wj = w + (size_t)j * m;
            for (int o = 0; o < m; o++)
                yr[o] += xj * wj[o];
        }
    }
#endif
}

/* One row's gates at one step: z (4U) holds the pre-activations on entry, the activations on
 * return; c_prev is zeros at t = 0. */
static void np_cell(int U, float *restrict z, const float *restrict c_prev, float *restrict c,
                    float *restrict h)
{
    float *zi = z, *zf = z + U, *zg = z + 2 * U, *zo = z + 3 * U;
    for (int u = 0; u < U; u++) {
        float i = np_sigmoid(zi[u]), f = np_sigmoid(zf[u]);
        float g = np_tanh(zg[u]), o = np_sigmoid(zo[u]);
        float cc = i * g + f * c_prev[u];
        zi[u] = i, zf[u] = f, zg[u] = g, zo[u] = o;
        c[u] = cc;
        h[u] = o * np_tanh(cc);
    }
}

/* Forward: gates (activations), cells and hs of every step of every row. whh_t (K, U, 4U);
 * zeros is U floats of zeros (the cell before the first step). */
void np_lstm_forward(int T, int K, int B, int U, const float *zx, const float *whh_t,
                     const int32_t *len, float *gates, float *cells, float *hs,
                     const float *zeros)
{
    const int G = 4 * U;
    const size_t step = (size_t)B; /* from a row to the same row one step later */
    for (int k = 0; k < K; k++) {
        const float *w = whh_t + (size_t)k * U * G;
        for (int t = 0; t < T; t++) {
            const float *x[4];
            float *y[4];
            int R = 0;
            for (int b = 0; b < B; b++) {
                const size_t row = ((size_t)k * T + t) * B + b;
                float *a = gates + row * G;
                if (t >= len[k * B + b]) { /* past this row's end: zeros */
                    memset(a, 0, sizeof(float) * G);
                    memset(cells + row * U, 0, sizeof(float) * U);
                    memset(hs + row * U, 0, sizeof(float) * U);
                    continue;
                }
                memcpy(a, zx + row * G, sizeof(float) * G);
                if (t == 0)
                    continue;
                x[R] = hs + (row - step) * U, y[R++] = a;
                if (R == 4) {
                    np_matmul(R, U, G, x, w, y);
                    R = 0;
                }
            }
            if (R > 0)
                np_matmul(R, U, G, x, w, y);
            for (int b = 0; b < B; b++) {
                const size_t row = ((size_t)k * T + t) * B + b;
                if (t < len[k * B + b])
                    np_cell(U, gates + row * G, t > 0 ? cells + (row - step) * U : zeros,
                            cells + row * U, hs + row * U);
            }
        }
    }
}

/* One row's gate gradients at one step, and the cell gradient carried to the step before. */
static void np_cell_back(int U, const float *restrict a, const float *restrict c,
                         const float *restrict c_prev, const float *restrict d_h,
                         const float *restrict dh, float *restrict dc, float *restrict d)
{
    for (int u = 0; u < U; u++) {
        const float i = a[u], f = a[U + u], g = a[2 * U + u], o = a[3 * U + u];
        const float tc = np_tanh(c[u]);
        const float dhu = d_h[u] + dh[u];
        const float dcu = dc[u] + dhu * o * (1.0f - tc * tc);
        d[u] = dcu * g * i * (1.0f - i);
        d[U + u] = dcu * c_prev[u] * f * (1.0f - f);
        d[2 * U + u] = dcu * i * (1.0f - g * g);
        d[3 * U + u] = dhu * tc * o * (1.0f - o);
        dc[u] = dcu * f;
    }
}

/* Backward through time: the gate gradients dz of every step from the output gradients d_hs.
 * whh (K, 4U, U); work is 2 B U floats of scratch (each row's carried dh and dc), zeros U
 * floats of zeros. */
void np_lstm_backward(int T, int K, int B, int U, const float *d_hs, const float *gates,
                      const float *cells, const float *whh, const int32_t *len, float *dz,
                      float *work, const float *zeros)
{
    const int G = 4 * U;
    const size_t step = (size_t)B;
    float *dh = work, *dc = work + (size_t)B * U; /* carried from step t + 1, per row */
    for (int k = 0; k < K; k++) {
        const float *w = whh + (size_t)k * G * U;
        memset(work, 0, sizeof(float) * 2 * B * U);
        for (int t = T - 1; t >= 0; t--) {
            const float *x[4];
            float *y[4];
            int R = 0;
            for (int b = 0; b < B; b++) {
                const size_t row = ((size_t)k * T + t) * B + b;
                float *d = dz + row * G;
                if (t >= len[k * B + b]) {
                    memset(d, 0, sizeof(float) * G);
                    continue;
                }
                const float *c_prev = t > 0 ? cells + (row - step) * U : zeros;
                float *dh_b = dh + (size_t)b * U;
                np_cell_back(U, gates + row * G, cells + row * U, c_prev, d_hs + row * U, dh_b,
                             dc + (size_t)b * U, d);
                memset(dh_b, 0, sizeof(float) * U);
                if (t == 0)
                    continue;
                x[R] = d, y[R++] = dh_b;
                if (R == 4) {
                    np_matmul(R, G, U, x, w, y);
                    R = 0;
                }
            }
            if (R > 0)
                np_matmul(R, G, U, x, w, y);
        }
    }
}
