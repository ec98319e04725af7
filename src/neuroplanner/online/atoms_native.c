/* The atoms encoder's rounds (networks/atoms.py) in C, and the same rounds recomputing only
 * the objects whose inputs changed since a cached pass.
 *
 * A round in three steps, each item computed by one function with one order of summation,
 * whichever items a round computes: (1) an object's projections h_i W1[r, q] for every
 * relation r and argument position q it has an atom in (the message MLP's first layer is
 * linear in [h_first, h_second]); (2) an atom's message relu(P_first + P_second + b1) W2 + b2
 * (2d: the first d to the first argument); (3) an object's update from the sum of its atoms'
 * messages (by relation, then position, then atom order), its unary bits and the nullary bits:
 * (z, c) = MLP_u([h, messages, unary, nullary]), h + sigmoid(z) (tanh(c) - h). So an item
 * recomputed from the same inputs gives the same bits.
 *
 * Rounds start from zero embeddings: an object's embedding after round t depends only on its
 * own and its neighbours' after round t - 1 and on its atoms. The incremental pass keeps every
 * round of an earlier pass (updated in place) and computes at round t only the objects whose
 * atoms differ from the cached graph's (`seed`) and those at or next to an object whose
 * embedding after round t - 1 came out different, bit for bit; every other object's value is
 * the cached one already. The full pass is the same loops over every item.
 *
 * Layout: H (slots, n, d), slot 0 zeros; with keep, slot t holds round t, else two slots in
 * turn. Atoms: src, dst (E) grouped by relation, relation r's at eoff[r] .. eoff[r + 1]; per
 * relation r and position q, indptr[(2 r + q) (n + 1) + i] .. [+ 1] index `eid`, the atoms
 * with object i at position q, in atom order. Weights as numpy's (inputs, outputs): w1 (k, 2d,
 * mh), b1 (k, mh), w2 (k, mh, 2d), b2 (k, 2d), wu1 (2d + u + z, mh), bu1 (mh), wu2 (mh, 2d),
 * bu2 (2d). exp and tanh as in training/lstm_native.c (a few units in the last place).
 */
#include <stdint.h>
#include <string.h>

#define MAXW 256 /* widest d, mh */

static inline float ax_exp(float x)
{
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

static inline float ax_tanh(float x)
{
    float x2 = x * x;
    float series = x * (1.0f + x2 * (-1.0f / 3.0f + x2 * (2.0f / 15.0f + x2 * (-17.0f / 315.0f
                   + x2 * (62.0f / 2835.0f)))));
    float formula = 1.0f - 2.0f / (1.0f + ax_exp(2.0f * x));
    return x2 < 0.0625f ? series : formula;
}

typedef struct {
    int n, e, k, u, z;
    const float *w1, *b1, *w2, *b2, *wu1, *bu1, *wu2, *bu2;
    const int32_t *src, *dst, *eoff, *indptr, *eid;
    const float *unary, *nullary;
    float *P, *M; /* (n, 2k, mh) projections, (e, 2d) messages of the current round */
} Net;

#define HAS(g, rq, i) ((g)->indptr[(size_t)(rq) * ((g)->n + 1) + (i) + 1] > \
                       (g)->indptr[(size_t)(rq) * ((g)->n + 1) + (i)])

/* The three steps, inlined into one round per width (D, MH constants for the common
   widths). Sums run over 8-float vectors (GCC's vector extension: the same arithmetic on
   every machine that compiles it, no reliance on the auto-vectoriser); D and MH must be
   multiples of 8 on this path, the scalar path below takes any width. */
typedef float v8 __attribute__((vector_size(32)));
typedef float v8u __attribute__((vector_size(32), aligned(4)));
typedef int32_t i8 __attribute__((vector_size(32)));
#define LD(p) (*(const v8u *)(p))
#define ST(p, v) (*(v8u *)(p) = (v))
#define MX 32 /* vectors per buffer: widths up to 256 */

static inline v8 relu8(v8 y)
{
    const v8 zero = {0};
    return (v8)((i8)y & (y > zero));
}

static inline __attribute__((always_inline)) void
project(const Net *g, int D, int MH, int i, const float *prev)
{
    const float *h = prev + (size_t)i * D;
    for (int rq = 0; rq < 2 * g->k; rq++) {
        if (!HAS(g, rq, i)) continue;
        const int r = rq >> 1, q = rq & 1;
        const float *w = g->w1 + ((size_t)r * 2 * D + (size_t)q * D) * MH;
        v8 y[MX] = {{0}};
        for (int x = 0; x < D; x++) {
            const v8 hx = {h[x], h[x], h[x], h[x], h[x], h[x], h[x], h[x]};
            for (int c = 0; c < MH / 8; c++) y[c] += hx * LD(w + (size_t)x * MH + 8 * c);
        }
        float *out = g->P + ((size_t)i * 2 * g->k + rq) * MH;
        for (int c = 0; c < MH / 8; c++) ST(out + 8 * c, y[c]);
    }
}

static inline __attribute__((always_inline)) void
message(const Net *g, int D, int MH, int r, int e)
{
    const float *pa = g->P + ((size_t)g->src[e] * 2 * g->k + 2 * r) * MH;
    const float *pb = g->P + ((size_t)g->dst[e] * 2 * g->k + 2 * r + 1) * MH;
    const float *b1 = g->b1 + (size_t)r * MH, *w2 = g->w2 + (size_t)r * MH * 2 * D;
    const float *b2 = g->b2 + (size_t)r * 2 * D;
    union { v8 v[MX]; float f[8 * MX]; } y;
    v8 out[2 * MX];
    for (int c = 0; c < MH / 8; c++)
        y.v[c] = relu8(LD(pa + 8 * c) + LD(pb + 8 * c) + LD(b1 + 8 * c));
    for (int o = 0; o < 2 * D / 8; o++) out[o] = LD(b2 + 8 * o);
    for (int c = 0; c < MH; c++) {
        const float s = y.f[c];
        const v8 yc = {s, s, s, s, s, s, s, s};
        for (int o = 0; o < 2 * D / 8; o++) out[o] += yc * LD(w2 + (size_t)c * 2 * D + 8 * o);
    }
    float *m = g->M + (size_t)e * 2 * D;
    for (int o = 0; o < 2 * D / 8; o++) ST(m + 8 * o, out[o]);
}

static inline __attribute__((always_inline)) void
update(const Net *g, int D, int MH, int i, const float *prev, float *dst)
{
    const int n = g->n;
    const float *h = prev + (size_t)i * D;
    union { v8 v[MX]; float f[8 * MX]; } agg, y, zc;
    for (int o = 0; o < D / 8; o++) agg.v[o] = (v8){0};
    for (int rq = 0; rq < 2 * g->k; rq++) {
        const int32_t *ip = g->indptr + (size_t)rq * (n + 1);
        const int q = rq & 1;
        for (int32_t j = ip[i]; j < ip[i + 1]; j++) {
            const float *m = g->M + (size_t)g->eid[j] * 2 * D + (size_t)q * D;
            for (int o = 0; o < D / 8; o++) agg.v[o] += LD(m + 8 * o);
        }
    }
    for (int c = 0; c < MH / 8; c++) y.v[c] = (v8){0};
    const float *w = g->wu1;
    for (int x = 0; x < D; x++) {
        const v8 s = {h[x], h[x], h[x], h[x], h[x], h[x], h[x], h[x]};
        for (int c = 0; c < MH / 8; c++) y.v[c] += s * LD(w + (size_t)x * MH + 8 * c);
    }
    for (int x = 0; x < D; x++) {
        const float a = agg.f[x];
        const v8 s = {a, a, a, a, a, a, a, a};
        for (int c = 0; c < MH / 8; c++) y.v[c] += s * LD(w + (size_t)(D + x) * MH + 8 * c);
    }
    for (int x = 0; x < g->u + g->z; x++) {
        const float b = x < g->u ? g->unary[(size_t)i * g->u + x] : g->nullary[x - g->u];
        if (b == 0.0f) continue; /* a zero bit adds nothing */
        const v8 s = {b, b, b, b, b, b, b, b};
        for (int c = 0; c < MH / 8; c++) y.v[c] += s * LD(w + (size_t)(2 * D + x) * MH + 8 * c);
    }
    for (int c = 0; c < MH / 8; c++) y.v[c] = relu8(y.v[c] + LD(g->bu1 + 8 * c));
    for (int o = 0; o < 2 * D / 8; o++) zc.v[o] = LD(g->bu2 + 8 * o);
    for (int c = 0; c < MH; c++) {
        const float s = y.f[c];
        const v8 yc = {s, s, s, s, s, s, s, s};
        for (int o = 0; o < 2 * D / 8; o++) zc.v[o] += yc * LD(g->wu2 + (size_t)c * 2 * D + 8 * o);
    }
    float out[8 * MX];
    for (int o = 0; o < D; o++) {
        const float gate = 1.0f / (1.0f + ax_exp(-zc.f[o]));
        out[o] = h[o] + gate * (ax_tanh(zc.f[D + o]) - h[o]);
    }
    memcpy(dst, out, sizeof(float) * D);
}

/* one round over the listed items: projections of `po`, messages of `mo`, updates of `uo`
   into `tmp` rows (nu, D) */
static inline __attribute__((always_inline)) void
round_items(const Net *g, int D, int MH, const float *prev, const int32_t *po, int np,
            const int32_t *mo, int nm, const int32_t *uo, int nu, float *tmp)
{
    for (int c = 0; c < np; c++) project(g, D, MH, po[c], prev);
    int r = 0;
    for (int c = 0; c < nm; c++) {
        const int e = mo[c];
        while (e >= g->eoff[r + 1]) r++;
        while (e < g->eoff[r]) r--;
        message(g, D, MH, r, e);
    }
    for (int c = 0; c < nu; c++) update(g, D, MH, uo[c], prev, tmp + (size_t)c * D);
}

#define ROUND_AT(D, MH)                                                                       \
    static void round_##D##_##MH(const Net *g, const float *prev, const int32_t *po, int np,  \
                                 const int32_t *mo, int nm, const int32_t *uo, int nu,        \
                                 float *tmp)                                                  \
    {                                                                                         \
        round_items(g, D, MH, prev, po, np, mo, nm, uo, nu, tmp);                             \
    }
ROUND_AT(16, 16)
ROUND_AT(16, 32)
ROUND_AT(32, 32)

static void round_any(const Net *g, int D, int MH, const float *prev, const int32_t *po,
                      int np, const int32_t *mo, int nm, const int32_t *uo, int nu, float *tmp)
{
    round_items(g, D, MH, prev, po, np, mo, nm, uo, nu, tmp);
}

/* the objects whose atoms differ between two graphs (src/dst/indptr/eid of each, unary) */
void atoms_seeds(int n, int k, int u, const int32_t *s0, const int32_t *d0, const int32_t *ip0,
                 const int32_t *id0, const float *un0, const int32_t *s1, const int32_t *d1,
                 const int32_t *ip1, const int32_t *id1, const float *un1, uint8_t *seed)
{
    for (int i = 0; i < n; i++) {
        int s = memcmp(un0 + (size_t)i * u, un1 + (size_t)i * u, sizeof(float) * u) != 0;
        for (int rq = 0; rq < 2 * k && !s; rq++) {
            const int32_t *a = ip0 + (size_t)rq * (n + 1), *b = ip1 + (size_t)rq * (n + 1);
            const int32_t len = a[i + 1] - a[i];
            if (len != b[i + 1] - b[i]) { s = 1; break; }
            const int32_t *o0 = (rq & 1) ? s0 : d0, *o1 = (rq & 1) ? s1 : d1;
            for (int32_t j = 0; j < len && !s; j++)
                s = o0[id0[a[i] + j]] != o1[id1[b[i] + j]];
        }
        seed[i] = (uint8_t)s;
    }
}

/* `rounds` rounds into H; slots 1..valid hold a cached pass over a graph whose atoms differ
   from this one's only at the objects marked in `seed` (valid 0: a full pass). Scratch:
   work (4 n + e int32), P (n 2k mh), M (e 2d), tmp (n d) floats. Returns the object-rounds
   computed; -1 when a width exceeds the buffers. */
long long atoms_embed(int n, int e, int d, int mh, int k, int u, int z, const float *w1,
                      const float *b1, const float *w2, const float *b2, const float *wu1,
                      const float *bu1, const float *wu2, const float *bu2, const int32_t *src,
                      const int32_t *dst, const int32_t *eoff, const int32_t *indptr,
                      const int32_t *eid, const float *unary, const float *nullary, int rounds,
                      int valid, int keep, float *H, const uint8_t *seed, int32_t *work,
                      float *P, float *M, float *tmp)
{
    if (d > MAXW || mh > MAXW || d % 8 || mh % 8) return -1;
    const Net g = {n, e, k, u, z, w1, b1, w2, b2, wu1, bu1, wu2, bu2, src, dst, eoff, indptr,
                   eid, unary, nullary, P, M};
    const size_t slot = (size_t)n * d;
    int32_t *changed = work, *cand = work + n, *proj = work + 2 * n, *stamp = work + 3 * n;
    int32_t *msg = work + 4 * n;
    /* stamp: bit 0 the object is a candidate this round, bit 1 it is projected */
    int nchanged = 0;
    long long done = 0;
    for (int t = 1; t <= rounds; t++) {
        const float *prev = H + (keep ? (size_t)(t - 1) : (size_t)((t - 1) & 1)) * slot;
        float *cur = H + (keep ? (size_t)t : (size_t)(t & 1)) * slot;
        int nc = 0, np = 0, nm = 0;
        const int full = t > valid;
        if (full) {
            for (int i = 0; i < n; i++) cand[nc++] = proj[np++] = i;
            for (int j = 0; j < e; j++) msg[nm++] = j;
        } else {
            for (int i = 0; i < n; i++) stamp[i] = 0;
            for (int i = 0; i < n; i++)
                if (seed[i]) { stamp[i] = 1; cand[nc++] = i; }
            for (int c = 0; c < nchanged; c++) {
                const int i = changed[c];
                if (!(stamp[i] & 1)) { stamp[i] |= 1; cand[nc++] = i; }
                for (int rq = 0; rq < 2 * k; rq++) {
                    const int32_t *ip = indptr + (size_t)rq * (n + 1);
                    const int32_t *other = (rq & 1) ? src : dst;
                    for (int32_t j = ip[i]; j < ip[i + 1]; j++) {
                        const int o = other[eid[j]];
                        if (!(stamp[o] & 1)) { stamp[o] |= 1; cand[nc++] = o; }
                    }
                }
            }
            /* the candidates' atoms (each once: from its first argument where that is a
               candidate too) and the objects whose projections they read */
            for (int c = 0; c < nc; c++) {
                const int i = cand[c];
                for (int rq = 0; rq < 2 * k; rq++) {
                    const int32_t *ip = indptr + (size_t)rq * (n + 1);
                    for (int32_t j = ip[i]; j < ip[i + 1]; j++) {
                        const int a = eid[j], x = src[a], y = dst[a];
                        if ((rq & 1) && (stamp[x] & 1)) continue;
                        msg[nm++] = a;
                        if (!(stamp[x] & 2)) { stamp[x] |= 2; proj[np++] = x; }
                        if (!(stamp[y] & 2)) { stamp[y] |= 2; proj[np++] = y; }
                    }
                }
            }
        }
        if (d == 16 && mh == 16) round_16_16(&g, prev, proj, np, msg, nm, cand, nc, tmp);
        else if (d == 16 && mh == 32) round_16_32(&g, prev, proj, np, msg, nm, cand, nc, tmp);
        else if (d == 32 && mh == 32) round_32_32(&g, prev, proj, np, msg, nm, cand, nc, tmp);
        else round_any(&g, d, mh, prev, proj, np, msg, nm, cand, nc, tmp);
        nchanged = 0;
        for (int c = 0; c < nc; c++) {
            const int i = cand[c];
            float *row = cur + (size_t)i * d;
            if (full || memcmp(tmp + (size_t)c * d, row, sizeof(float) * d) != 0) {
                memcpy(row, tmp + (size_t)c * d, sizeof(float) * d);
                changed[nchanged++] = i;
            }
        }
        done += nc;
    }
    return done;
}
