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
#if defined(__AVX512F__)
#include <immintrin.h>
#endif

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

/* One row's gates at one step: z (4U) holds the pre-activations on entry, the activations on
 * return; c_prev is zeros at t = 0. np_cell_back: that row's gate gradients at one step, and
 * the cell gradient carried to the step before. */
#if defined(__AVX512F__)
/* The same functions on 16 lanes: exp's 2^n by scalef, the divisions by a reciprocal
 * estimate and one Newton step (within an ulp or two of the division). */
static inline __m512 v_exp(__m512 x)
{
    x = _mm512_max_ps(_mm512_min_ps(x, _mm512_set1_ps(88.0f)), _mm512_set1_ps(-87.0f));
    const __m512 fn = _mm512_roundscale_ps(
        _mm512_fmadd_ps(x, _mm512_set1_ps(1.44269504088896341f), _mm512_set1_ps(0.5f)),
        _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC);
    __m512 r = _mm512_fnmadd_ps(fn, _mm512_set1_ps(0.693359375f), x);
    r = _mm512_fmadd_ps(fn, _mm512_set1_ps(2.12194440e-4f), r);
    __m512 p = _mm512_set1_ps(1.9875691500e-4f);
    p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.3981999507e-3f));
    p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(8.3334519073e-3f));
    p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(4.1665795894e-2f));
    p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.6666665459e-1f));
    p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(5.0000001201e-1f));
    p = _mm512_fmadd_ps(p, _mm512_mul_ps(r, r), _mm512_add_ps(r, _mm512_set1_ps(1.0f)));
    return _mm512_scalef_ps(p, fn);
}

static inline __m512 v_recip(__m512 d)
{
    const __m512 r = _mm512_rcp14_ps(d);
    return _mm512_fmadd_ps(_mm512_fnmadd_ps(d, r, _mm512_set1_ps(1.0f)), r, r);
}

static inline __m512 v_sigmoid(__m512 x)
{
    const __m512 one = _mm512_set1_ps(1.0f);
    return v_recip(_mm512_add_ps(one, v_exp(_mm512_sub_ps(_mm512_setzero_ps(), x))));
}

static inline __m512 v_tanh(__m512 x)
{
    const __m512 one = _mm512_set1_ps(1.0f), x2 = _mm512_mul_ps(x, x);
    __m512 s = _mm512_set1_ps(62.0f / 2835.0f);
    s = _mm512_fmadd_ps(s, x2, _mm512_set1_ps(-17.0f / 315.0f));
    s = _mm512_fmadd_ps(s, x2, _mm512_set1_ps(2.0f / 15.0f));
    s = _mm512_fmadd_ps(s, x2, _mm512_set1_ps(-1.0f / 3.0f));
    s = _mm512_mul_ps(x, _mm512_fmadd_ps(s, x2, one));
    const __m512 e = v_exp(_mm512_add_ps(x, x));
    const __m512 f = _mm512_fnmadd_ps(_mm512_set1_ps(2.0f), v_recip(_mm512_add_ps(one, e)), one);
    return _mm512_mask_blend_ps(_mm512_cmp_ps_mask(x2, _mm512_set1_ps(0.0625f), _CMP_LT_OQ), f, s);
}

static inline __mmask16 v_mask(int n) { return n >= 16 ? 0xFFFF : (__mmask16)((1u << n) - 1); }

#define LD(p) _mm512_maskz_loadu_ps(mk, (p))
#define ST(p, v) _mm512_mask_storeu_ps((p), mk, (v))

static void np_cell(int U, float *restrict z, const float *restrict c_prev, float *restrict c,
                    float *restrict h)
{
    for (int u = 0; u < U; u += 16) {
        const __mmask16 mk = v_mask(U - u);
        const __m512 i = v_sigmoid(LD(z + u)), f = v_sigmoid(LD(z + U + u));
        const __m512 g = v_tanh(LD(z + 2 * U + u)), o = v_sigmoid(LD(z + 3 * U + u));
        const __m512 cc = _mm512_fmadd_ps(f, LD(c_prev + u), _mm512_mul_ps(i, g));
        ST(z + u, i), ST(z + U + u, f), ST(z + 2 * U + u, g), ST(z + 3 * U + u, o);
        ST(c + u, cc);
        ST(h + u, _mm512_mul_ps(o, v_tanh(cc)));
    }
}

static void np_cell_back(int U, const float *restrict a, const float *restrict c,
                         const float *restrict c_prev, const float *restrict d_h,
                         const float *restrict dh, float *restrict dc, float *restrict d)
{
    const __m512 one = _mm512_set1_ps(1.0f);
    for (int u = 0; u < U; u += 16) {
        const __mmask16 mk = v_mask(U - u);
        const __m512 i = LD(a + u), f = LD(a + U + u), g = LD(a + 2 * U + u);
        const __m512 o = LD(a + 3 * U + u), tc = v_tanh(LD(c + u));
        const __m512 dhu = _mm512_add_ps(LD(d_h + u), LD(dh + u));
        const __m512 dcu = _mm512_fmadd_ps(
            _mm512_mul_ps(dhu, o), _mm512_fnmadd_ps(tc, tc, one), LD(dc + u));
        ST(d + u, _mm512_mul_ps(_mm512_mul_ps(dcu, g), _mm512_mul_ps(i, _mm512_sub_ps(one, i))));
        ST(d + U + u, _mm512_mul_ps(_mm512_mul_ps(dcu, LD(c_prev + u)),
                                    _mm512_mul_ps(f, _mm512_sub_ps(one, f))));
        ST(d + 2 * U + u, _mm512_mul_ps(_mm512_mul_ps(dcu, i), _mm512_fnmadd_ps(g, g, one)));
        ST(d + 3 * U + u, _mm512_mul_ps(_mm512_mul_ps(dhu, tc),
                                        _mm512_mul_ps(o, _mm512_sub_ps(one, o))));
        ST(dc + u, _mm512_mul_ps(dcu, f));
    }
}
#undef LD
#undef ST
#else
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

#endif

/* y[r] (m) += x[r] (n) times w (n, m), row-major, for R <= 4 rows at once. */
#if defined(__AVX512F__)
/* Columns o0 .. o0 + 16 NB of all R rows: R x NB sums in registers, so that each load of w
 * serves every row and 4 R chains of multiply-adds run side by side (one chain waits four
 * cycles for each multiply-add: a short row alone would leave the unit idle). */
static inline __attribute__((always_inline)) void np_mm_block(
    const int R, const int NB, int n, int m, int o0, const float *const *x,
    const float *restrict w, float *const *y)
{
    __mmask16 mk[4];
    __m512 acc[4][4], wv[4];
    for (int q = 0; q < NB; q++)
        mk[q] = v_mask(m - o0 - 16 * q);
    for (int r = 0; r < R; r++)
        for (int q = 0; q < NB; q++)
            acc[r][q] = _mm512_maskz_loadu_ps(mk[q], y[r] + o0 + 16 * q);
    for (int j = 0; j < n; j++) {
        const float *wj = w + (size_t)j * m + o0;
        for (int q = 0; q < NB; q++)
            wv[q] = _mm512_maskz_loadu_ps(mk[q], wj + 16 * q);
        for (int r = 0; r < R; r++) {
            const __m512 xr = _mm512_set1_ps(x[r][j]);
            for (int q = 0; q < NB; q++)
                acc[r][q] = _mm512_fmadd_ps(xr, wv[q], acc[r][q]);
        }
    }
    for (int r = 0; r < R; r++)
        for (int q = 0; q < NB; q++)
            _mm512_mask_storeu_ps(y[r] + o0 + 16 * q, mk[q], acc[r][q]);
}

#define NP_MM(r, nb)                                                                          \
    case 4 * (r) + (nb):                                                                     \
        np_mm_block(r, nb, n, m, o0, x, w, y);                                               \
        break
static void np_matmul(int R, int n, int m, const float *const *x, const float *restrict w,
                      float *const *y)
{
    for (int o0 = 0; o0 < m; o0 += 64) {
        const int left = (m - o0 + 15) / 16, nb = left < 4 ? left : 4;
        switch (4 * R + nb) { /* constant R and NB: the compiler keeps the sums in registers */
            NP_MM(1, 1); NP_MM(1, 2); NP_MM(1, 3); NP_MM(1, 4);
            NP_MM(2, 1); NP_MM(2, 2); NP_MM(2, 3); NP_MM(2, 4);
            NP_MM(3, 1); NP_MM(3, 2); NP_MM(3, 3); NP_MM(3, 4);
            NP_MM(4, 1); NP_MM(4, 2); NP_MM(4, 3); NP_MM(4, 4);
        }
    }
}
#undef NP_MM
#else
static void np_matmul(int R, int n, int m, const float *const *x, const float *restrict w,
                      float *const *y)
{
    for (int r = 0; r < R; r++) {
        float *restrict yr = y[r];
        for (int j = 0; j < n; j++) {
            const float xj = x[r][j];
            const float *restrict wj = w + (size_t)j * m;
            for (int o = 0; o < m; o++)
                yr[o] += xj * wj[o];
        }
    }
}
#endif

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
