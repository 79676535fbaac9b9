/*
 * The estimation's tile GP in Q62 fixed point (see swarmfw/tile_gp.h).
 */
/* Its dot products and exponentials are most of the estimation's cycles: -O2 even in the -Os
 * image, so that the 128-bit helpers of wide.h are inlined (see fft.c). */
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("O2")
#endif

#include "swarmfw/tile_gp.h"

#include <stddef.h>

#include "estimation/est_float.h"
#include "estimation/wide.h"
#include "swarmfw/cost_model.h"
#include "swarmfw/status.h"

/* exp(-i), i = 0..43, and exp(-j / 64), j = 0..63, Q62, rounded. */
static const uint64_t exp_int_q62[44] = {
	4611686018427387904ull, 1696544475317221319ull, 624123833502197200ull, 229602327090566617ull,
	84465975781740359ull, 31073295968587224ull, 11431226756278700ull, 4205313311003847ull,
	1547048310802923ull, 569127268043403ull, 209370221323237ull, 77023000018334ull,
	28335178204093ull, 10423929523215ull, 3834749367811ull, 1410725454463ull, 518976891834ull,
	190920928949ull, 70235884650ull, 25838337995ull, 9505393342ull, 3496838791ull, 1286415100ull,
	473245668ull, 174097352ull, 64046837ull, 23561514ull, 8667797ull, 3188704ull, 1173059ull,
	431544ull, 158756ull, 58403ull, 21485ull, 7904ull, 2908ull, 1070ull, 394ull, 145ull, 53ull,
	20ull, 7ull, 3ull, 1ull,
};

static const uint64_t exp_frac_q62[64] = {
	4611686018427387904ull, 4540188453729421605ull, 4469799356029710115ull,
	4400501540140318564ull, 4332278087304955805ull, 4265112341068334641ull,
	4198987903209571687ull, 4133888629738634021ull, 4069798626954855183ull,
	4006702247566558211ull, 3944584086870838351ull, 3883428978992572748ull,
	3823221993181738881ull, 3763948430168137758ull, 3705593818572631895ull,
	3648143911374021882ull, 3591584682430698961ull, 3535902323056224374ull,
	3481083238647999443ull, 3427114045368203260ull, 3373981566876187687ull,
	3321672831111531860ull, 3270175067126970821ull, 3219475701970425034ull,
	3169562357615369557ull, 3120422847938793425ull, 3072045175746011435ull,
	3024417529841601942ull, 2977528282145755564ull, 2931365984855330749ull,
	2885919367648923101ull, 2841177334935266083ull, 2797128963144291325ull,
	2753763498060187135ull, 2711070352195804117ull, 2669039102207766849ull,
	2627659486351660544ull, 2586921401976671383ull, 2546814903059068855ull,
	2507330197773927898ull, 2468457646104498006ull, 2430187757488635638ull,
	2392511188501725296ull, 2355418740575523594ull, 2318901357752369368ull,
	2282950124474211531ull, 2247556263405914872ull, 2212711133292312373ull,
	2178406226848480851ull, 2144633168682724842ull, 2111383713251761637ull,
	2078649742847608236ull, 2046423265615678724ull, 2014696413603608203ull,
	1983461440840326902ull, 1952710721444915486ull, 1922436747764779840ull,
	1892632128542690785ull, 1863289587112241203ull, 1834401959621280010ull,
	1805962193282889230ull, 1777963344653477157ull, 1750398577937567208ull,
	1723261163318868591ull,
};

/* exp(-g) = sum (-g)^k / k!, k = 0..7, Q62: for g < 1/64 the first omitted term is < 2^-63. */
static const int64_t exp_poly_q62[8] = {
	4611686018427387904LL, -4611686018427387904LL, 2305843009213693952LL, -768614336404564651LL,
	192153584101141163LL, -38430716820228233LL, 6405119470038039LL, -915017067148291LL,
};

/* t = d2 kinv / 2^KINV_SHIFT in Q58 */
#define KINV_SHIFT 26u
/* t >= 43: exp(-t) < 2^-62 */
#define T_CUTOFF_Q58 ((uint64_t)43 << 58)
/* sqrt(n) <= 2^3 for n <= 64: headroom of partial sums over the largest entry */
#define NORM_BITS 3

uint64_t tgp_exp_q62(uint64_t t_q58)
{
	if (t_q58 >= T_CUTOFF_Q58) {
		return 0u;
	}
	const uint32_t i = (uint32_t)(t_q58 >> 58);
	const uint32_t j = (uint32_t)(t_q58 >> 52) & 63u;
	const int64_t g = (int64_t)((t_q58 & ((1ull << 52) - 1u)) << 4); /* Q62, < 2^56 */
	int64_t p = exp_poly_q62[7];
	for (int k = 6; k >= 0; k--) {
		p = exp_poly_q62[k] + w128_mul_q62(g, p);
	}
	const int64_t e = w128_mul_q62((int64_t)exp_int_q62[i], (int64_t)exp_frac_q62[j]);
	const int64_t r = w128_mul_q62(e, p);
	return r < 0 ? 0u : (uint64_t)r;
}

int32_t tgp_kernel_check(const struct tgp_kernel *kernel)
{
	if (kernel == NULL || kernel->length_um < TGP_LENGTH_MIN_UM ||
	    kernel->length_um > TGP_LENGTH_MAX_UM || !est_isfinite(kernel->noise_ratio) ||
	    !(kernel->noise_ratio >= est_pow2f(-TGP_RATIO_MIN_LOG2)) ||
	    !(kernel->noise_ratio <= (float)TGP_RATIO_MAX)) {
		return FW_ERR_INVALID_ARG;
	}
	return FW_OK;
}

static uint32_t align8(uint32_t v)
{
	return (v + 7u) & ~7u;
}

uint32_t tgp_wide(float noise_ratio)
{
	return noise_ratio < est_pow2f(-TGP_Q30_RATIO_MIN_LOG2) ? 1u : 0u;
}

uint32_t tgp_points_max(float noise_ratio)
{
	return tgp_wide(noise_ratio) ? TGP_POINTS_MAX_Q62 : TGP_POINTS_MAX;
}

uint32_t tgp_arena_bytes(uint32_t n, float noise_ratio)
{
	if (!tgp_wide(noise_ratio)) {
		/* u, y, then the navigation GP's factor: chol, inv_mant, inv_exp, z, work */
		return align8(8u * n) + align8(4u * n) + align8(2u * n * (n + 1u)) + 4u * align8(4u * n);
	}
	/* u, v, chol, inv, bits, each aligned to 8 */
	return align8(8u * n) + align8(8u * n) + align8(4u * n * (n + 1u)) + align8(8u * n) +
	       align8(n);
}

/* floor(2^k / d) for 0 < d < 2^63, k < 127, when the quotient is below 2^64 (and the
 * remainder, in *rem if not NULL). Long division, one bit per round. */
static uint64_t div_pow2(uint32_t k, uint64_t d, uint64_t *rem)
{
	uint64_t r = 0;
	uint64_t q = 0;
	for (int32_t bit = (int32_t)k; bit >= 0; bit--) {
		r = (r << 1) | (bit == (int32_t)k ? 1u : 0u);
		q <<= 1;
		if (r >= d) {
			r -= d;
			q |= 1u;
		}
	}
	if (rem != NULL) {
		*rem = r;
	}
	return q;
}

/* floor(a / d) for 0 <= a < 2^127, 0 < d < 2^126, when the quotient is below 2^64. */
static uint64_t div_w128(struct w128 a, struct w128 d)
{
	struct w128 r = {0u, 0u};
	uint64_t q = 0;
	for (int32_t bit = 126; bit >= 0; bit--) {
		r = w128_shl(r, 1);
		r.lo |= ((bit >= 64 ? (a.hi >> (bit - 64)) : (a.lo >> bit)) & 1u);
		q <<= 1;
		if (!w128_negative(w128_sub(r, d))) {
			r = w128_sub(r, d);
			q |= 1u;
		}
	}
	return q;
}

/* eps = r^2 / (1 + r^2) in Q62, exactly from the float r (rounded down, at least 1): with
 * r = m 2^e (m the 24-bit mantissa), eps = m^2 / (m^2 + 2^-2e). */
static int64_t eps_q62_of(float r)
{
	const int32_t er = est_exponent_of(r);
	const uint64_t m = (uint64_t)(int32_t)est_ldexpf(r, 23 - er); /* [2^23, 2^24) */
	const int32_t e2 = 2 * (er - 23);                             /* r^2 = m^2 2^e2 */
	struct w128 num = w128_mul_u64(m, m);
	struct w128 one = w128_of_i64(1);
	if (e2 >= 0) {
		num = w128_shl(num, (uint32_t)e2);
	} else {
		one = w128_shl(one, (uint32_t)(-e2));
	}
	const struct w128 den = w128_add(num, one);
	/* num 2^62 / den: scale both down until num 2^62 fits 127 bits */
	struct w128 a = num;
	struct w128 d = den;
	while (w128_bits(a) > 64u) {
		a = w128_sar(a, 1);
		d = w128_sar(d, 1);
	}
	const uint64_t q = div_w128(w128_shl(a, 62), d);
	return q == 0u ? 1 : (int64_t)q;
}

/* floor(sqrt(a)) for 0 <= a < 2^126, bit by bit. */
static uint64_t isqrt_w128(struct w128 a)
{
	struct w128 rem = a;
	struct w128 root = {0u, 0u};
	struct w128 bit = {0u, 1ull << 62}; /* 2^126 */

	while (bit.hi > rem.hi || (bit.hi == rem.hi && bit.lo > rem.lo)) {
		bit = w128_sar(bit, 2);
		if (bit.hi == 0u && bit.lo == 0u) {
			return 0u;
		}
	}
	while (bit.hi != 0u || bit.lo != 0u) {
		const struct w128 t = w128_add(root, bit);
		if (rem.hi > t.hi || (rem.hi == t.hi && rem.lo >= t.lo)) {
			rem = w128_sub(rem, t);
			root = w128_add(w128_sar(root, 1), bit);
		} else {
			root = w128_sar(root, 1);
		}
		bit = w128_sar(bit, 2);
	}
	return root.lo;
}

/* t in Q58 of a squared distance in um^2 (d2 < 2^44), saturated at the cutoff. */
static uint64_t t_of_d2(uint64_t d2, uint64_t kinv)
{
	const struct w128 p = w128_mul_u64(d2, kinv);
	/* p >> KINV_SHIFT, saturated */
	if ((p.hi >> KINV_SHIFT) != 0u) {
		return T_CUTOFF_Q58;
	}
	const uint64_t t = (p.lo >> KINV_SHIFT) | (p.hi << (64u - KINV_SHIFT));
	return t >= T_CUTOFF_Q58 ? T_CUTOFF_Q58 : t;
}

static uint64_t sq_um(int32_t d)
{
	const uint32_t a = (uint32_t)(d < 0 ? -(int64_t)d : (int64_t)d);
	return gp_mul_u64(a, a); /* < 2^44: the coordinates are bounded */
}

/* x / L_kk for x in Q(62 + s), s = 62 - h: reduce by L_kk's bits, times the reciprocal. */
static int64_t div_pivot(const struct tgp_job *job, struct w128 x, uint32_t k)
{
	const uint32_t b = job->bits[k];
	const int64_t xs = w128_round_shift_i64(x, b);
	const uint64_t mag = xs < 0 ? 0u - (uint64_t)xs : (uint64_t)xs;
	struct w128 p = w128_mul_u64(mag, job->inv[k]);
	p = w128_add(p, w128_shl(w128_of_i64(1), 61));
	const int64_t q = (int64_t)((p.lo >> 62) | (p.hi << 2));
	return xs < 0 ? -q : q;
}

/* Phases of a job (0: not begun). */
enum {
	TGP_IDLE = 0,
	TGP_SETUP,    /* constants, the arrays */
	TGP_CONVERT,  /* the points to um, the values to Q62 */
	TGP_CHOL,     /* row by row: columns, then the pivot */
	TGP_FORWARD,  /* z = L^-1 y, two passes */
	TGP_BACK,     /* alpha = L^-T z, two passes */
	TGP_FACTORS,  /* the factor given back; e_x of the grid's abscissae */
	TGP_BETA,     /* column b: rho e_y(b) alpha */
	TGP_MEAN,     /* column b: the mean at each abscissa */
	/* the Q30 path */
	TGP_Q30_CONVERT, /* the points to Q24 length scales, the values to Q30 */
	TGP_Q30_FACTOR,  /* the navigation GP's Cholesky and z = L^-1 y */
	TGP_Q30_BACK,    /* alpha = L^-T z, two passes */
	TGP_Q30_FACTORS, /* the factor given back; e_x of the grid's abscissae */
	TGP_Q30_BETA,    /* column b: rho e_y(b) alpha */
	TGP_Q30_MEAN,    /* column b: the mean at each abscissa */
	TGP_DONE
};

int32_t tgp_job_begin(struct tgp_job *job, struct arena *a, const struct tgp_kernel *kernel,
		      const int16_t *samples, uint32_t stride, uint32_t value_index, int32_t value_exp,
		      const uint16_t *index, uint32_t n, int32_t origin_x_um, int32_t origin_y_um,
		      const int32_t *grid_x_um, uint32_t na, const int32_t *grid_y_um, uint32_t nb)
{
	if (job == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	job->phase = TGP_IDLE;
	if (a == NULL || grid_x_um == NULL || grid_y_um == NULL ||
	    (n != 0u && (samples == NULL || index == NULL)) || tgp_kernel_check(kernel) != FW_OK ||
	    stride < 3u || value_index < 2u || value_index >= stride || na == 0u || nb == 0u ||
	    na > TGP_GRID_MAX || nb > TGP_GRID_MAX || value_exp < -64 || value_exp > 64) {
		return FW_ERR_INVALID_ARG;
	}
	if (n > tgp_points_max(kernel->noise_ratio)) {
		return FW_ERR_NO_MEMORY;
	}
	const int64_t lim = TGP_COORD_MAX_UM;
	for (uint32_t k = 0; k < na; k++) {
		const int64_t d = (int64_t)grid_x_um[k] - origin_x_um;
		if (d > lim || d < -lim) {
			return FW_ERR_INVALID_ARG;
		}
	}
	for (uint32_t k = 0; k < nb; k++) {
		const int64_t d = (int64_t)grid_y_um[k] - origin_y_um;
		if (d > lim || d < -lim) {
			return FW_ERR_INVALID_ARG;
		}
	}
	*job = (struct tgp_job){
		.arena = a, .samples = samples, .index = index, .grid_x_um = grid_x_um,
		.grid_y_um = grid_y_um, .stride = stride, .value_index = value_index,
		.value_exp = value_exp, .n = n, .na = na, .nb = nb, .origin_x_um = origin_x_um,
		.origin_y_um = origin_y_um, .phase = TGP_SETUP, .status = FW_ERR_BUSY,
		.wide = tgp_wide(kernel->noise_ratio), .length_um = kernel->length_um,
	};
	job->noise_ratio = kernel->noise_ratio;
	arena_mark(a, &job->mark);
	return FW_OK;
}

static int32_t job_fail(struct tgp_job *job, int32_t status)
{
	arena_release(job->arena, job->mark);
	job->phase = TGP_DONE;
	job->status = status;
	return status;
}

/* um from the origin to Q24 length scales: d 2^24 / l, rounded toward zero; |d| <= 2e6 um and
 * l >= 1 mm: below 2^35 (the factor's u needs |u| < 2^29: 32 length scales, refused past). */
static int64_t q24_of(const struct tgp_job *job, int64_t d_um)
{
	return (d_um * ((int64_t)1 << 24)) / (int64_t)job->length_um;
}

/* The kernel's constants (a slice's work, not begin's: long divisions). */
static int32_t derive(struct tgp_job *job)
{
	if (!job->wide) {
		/* the navigation GP's constants: sigma_v = 1, sigma_n = r (the mean needs only r) */
		const struct gp_kernel k = {1.0f, (float)job->length_um * 1e-6f, job->noise_ratio};
		if (gp_kernel_derive(&k, &job->fx) != FW_OK) {
			return FW_ERR_INVALID_ARG;
		}
		job->eps_bits = wide_bits_i64(job->fx.eps_q60 >> 28); /* eps as Q32 */
		return FW_OK;
	}
	const uint64_t l = job->length_um;
	job->kinv = div_pow2(58u + KINV_SHIFT, 2u * l * l, NULL);
	job->eps_q62 = eps_q62_of(job->noise_ratio);
	job->rho_q62 = ((int64_t)1 << 62) - job->eps_q62;
	job->eps_bits = wide_bits_i64(job->eps_q62);
	return FW_OK;
}

static int32_t setup_q30(struct tgp_job *job)
{
	void *p[2] = {NULL, NULL};
	const uint32_t n = job->n;
	const uint32_t sizes[2] = {8u * n, 4u * n};
	for (uint32_t k = 0; k < 2; k++) {
		const int32_t st = arena_alloc(job->arena, sizes[k], 8u, &p[k]);
		if (st != FW_OK) {
			return st;
		}
	}
	arena_mark(job->arena, &job->mark_factor);
	job->u30 = (int32_t *)p[0];
	job->y30 = (int32_t *)p[1];
	for (uint32_t a = 0; a < job->na; a++) {
		job->grid_x_q24[a] = (int32_t)q24_of(job, (int64_t)job->grid_x_um[a] - job->origin_x_um);
	}
	for (uint32_t b = 0; b < job->nb; b++) {
		job->grid_y_q24[b] = (int32_t)q24_of(job, (int64_t)job->grid_y_um[b] - job->origin_y_um);
	}
	return FW_OK;
}

static int32_t setup(struct tgp_job *job)
{
	void *p[5] = {NULL, NULL, NULL, NULL, NULL};
	const uint32_t n = job->n;
	const uint32_t sizes[5] = {8u * n, 8u * n, 4u * n * (n + 1u), 8u * n, n};

	if (n == 0u) {
		return FW_OK;
	}
	for (uint32_t k = 0; k < 5; k++) {
		const int32_t st = arena_alloc(job->arena, sizes[k], 8u, &p[k]);
		if (st != FW_OK) {
			return st;
		}
		if (k == 1u) {
			arena_mark(job->arena, &job->mark_factor); /* u and v stay, the rest goes */
		}
	}
	job->u = (int32_t *)p[0];
	job->v = (int64_t *)p[1];
	job->chol = (int64_t *)p[2];
	job->inv = (uint64_t *)p[3];
	job->bits = (uint8_t *)p[4];
	return FW_OK;
}

/* Points [i, i + count): coordinates relative to the origin (um), values to Q62. */
static int32_t convert(struct tgp_job *job, uint32_t count)
{
	for (uint32_t k = job->i; k < job->i + count; k++) {
		const int16_t *s = job->samples + (uint32_t)job->index[k] * job->stride;
		const int64_t dx = (int64_t)s[0] * 1000 - job->origin_x_um;
		const int64_t dy = (int64_t)s[1] * 1000 - job->origin_y_um;
		if (dx > TGP_COORD_MAX_UM || dx < -TGP_COORD_MAX_UM || dy > TGP_COORD_MAX_UM ||
		    dy < -TGP_COORD_MAX_UM) {
			return FW_ERR_INVALID_ARG;
		}
		job->u[2u * k] = (int32_t)dx;
		job->u[2u * k + 1u] = (int32_t)dy;
		/* |value| < 2^15: y / 2^15 in Q62 is exact */
		job->v[k] = (int64_t)s[job->value_index] * ((int64_t)1 << 47);
	}
	return FW_OK;
}

/* rho c(x_i, x_j) in Q62. */
static int64_t matrix_entry(const struct tgp_job *job, uint32_t i, uint32_t j)
{
	const uint64_t d2 = sq_um(job->u[2u * i] - job->u[2u * j]) +
			    sq_um(job->u[2u * i + 1u] - job->u[2u * j + 1u]);
	return w128_mul_q62((int64_t)tgp_exp_q62(t_of_d2(d2, job->kinv)), job->rho_q62);
}

static const int64_t *row_of(const struct tgp_job *job, uint32_t i)
{
	return job->chol + i * (i + 1u) / 2u;
}

/* sum_k a[k] b[k], k < count, exactly. */
static struct w128 dot(const int64_t *a, const int64_t *b, uint32_t count)
{
	struct w128 s = {0u, 0u};
	for (uint32_t k = 0; k < count; k++) {
		s = w128_add(s, w128_mul_s64(a[k], b[k]));
	}
	return s;
}

/* Columns [j, j + cols) of row i. Returns the multiply-adds done. */
static uint32_t chol_columns(struct tgp_job *job, uint32_t i, uint32_t j, uint32_t cols)
{
	int64_t *const row_i = job->chol + i * (i + 1u) / 2u;
	uint32_t macs = 0;
	for (const uint32_t end = j + cols; j < end; j++) {
		const struct w128 k = w128_shl(w128_of_i64(matrix_entry(job, i, j)), 62);
		const struct w128 x = w128_sub(k, dot(row_i, row_of(job, j), j));
		row_i[j] = div_pivot(job, x, j);
		macs += j;
	}
	return macs;
}

/* The pivot of row i: 1 less the row's squares, its root and reciprocal. 0: it failed. */
static int chol_pivot(struct tgp_job *job, uint32_t i)
{
	int64_t *const row_i = job->chol + i * (i + 1u) / 2u;
	const struct w128 one = {0u, 1ull << 60}; /* 2^124: 1 in Q124 */
	const struct w128 p = w128_sub(one, dot(row_i, row_i, i));
	/* exact pivots are >= eps; below eps / 2 the arithmetic has failed */
	const struct w128 floor_q124 = w128_shl(w128_of_i64(job->eps_q62), 61);
	if (w128_negative(w128_sub(p, floor_q124))) {
		return 0;
	}
	const uint64_t l = isqrt_w128(p); /* Q62, in [2^38, 2^62] */
	const uint32_t b = wide_bits_i64((int64_t)l);
	uint64_t rem = 0;
	uint64_t q = div_pow2(62u + b, l, &rem);
	q += (rem >= l - rem) ? 1u : 0u; /* round to nearest */
	row_i[i] = (int64_t)l;
	job->bits[i] = (uint8_t)b;
	job->inv[i] = q;
	return 1;
}

/* Bits of |x| for a Q62 headroom bound: |x| <= 2^(bits - 62 + h). */
static uint32_t max_bits(uint32_t current, int64_t v)
{
	const uint32_t b = wide_bits_i64(v);
	return b > current ? b : current;
}

/* Rows [i, i + rows) of z = L^-1 y, in place: row i reads y_i from v[i], then writes z_i
 * there, which is what the later rows read. */
static uint32_t forward_rows(struct tgp_job *job, uint32_t rows, const int64_t *y_q62)
{
	const uint32_t i0 = job->i;
	uint32_t macs = 0;
	for (uint32_t i = i0; i < i0 + rows; i++) {
		const struct w128 yi = w128_shl(w128_of_i64(y_q62[i]), (uint32_t)(62 - job->h_z));
		const struct w128 x = w128_sub(yi, dot(row_of(job, i), job->v, i));
		job->v[i] = div_pivot(job, x, i);
		job->vmax_bits = max_bits(job->vmax_bits, job->v[i]);
		macs += i;
	}
	return macs;
}

/* Rows of alpha = L^-T z, from the last: row i of the pass is n - 1 - job->i. */
static uint32_t back_rows(struct tgp_job *job, uint32_t rows, const int64_t *z)
{
	const uint32_t n = job->n;
	uint32_t macs = 0;
	for (uint32_t r = job->i; r < job->i + rows; r++) {
		const uint32_t i = n - 1u - r;
		struct w128 s = {0u, 0u};
		for (uint32_t k = i + 1u; k < n; k++) {
			s = w128_add(s, w128_mul_s64(row_of(job, k)[i], job->v[k]));
		}
		const int32_t up = 62 - job->h_alpha + job->h_z; /* z: Q(62 - h_z) -> Q(124 - h_alpha) */
		const struct w128 zi = w128_shl(w128_of_i64(z[i]), (uint32_t)up);
		job->v[i] = div_pivot(job, w128_sub(zi, s), i);
		job->vmax_bits = max_bits(job->vmax_bits, job->v[i]);
		macs += n - 1u - i;
	}
	return macs;
}

/*
 * The solves need their right-hand side while they overwrite v, and a second pass needs the
 * first's input again. Keeping copies would cost 8n bytes the arena does not have, so a pass
 * recomputes its right-hand side: y from the samples (exact), z by the forward solve.
 */
static void reload_y(struct tgp_job *job)
{
	for (uint32_t k = 0; k < job->n; k++) {
		const int16_t *s = job->samples + (uint32_t)job->index[k] * job->stride;
		job->v[k] = (int64_t)s[job->value_index] * ((int64_t)1 << 47);
	}
}

/* -log2(eps) / 2, rounded up: |alpha| <= |z| / sqrt(eps) */
static int32_t half_eps_bits(const struct tgp_job *job)
{
	return (int32_t)((62u - job->eps_bits + 1u + 1u) / 2u) + 1;
}

/* A grid coordinate's e^{-d^2 / (2 l^2)}, Q62. */
static int64_t factor(const struct tgp_job *job, int32_t grid_um, int32_t origin_um, int32_t u)
{
	const int32_t d = (int32_t)((int64_t)grid_um - origin_um) - u;
	return (int64_t)tgp_exp_q62(t_of_d2(sq_um(d), job->kinv));
}

/* ---- the Q30 path: the navigation GP's arithmetic ------------------------------------------ */

static int32_t convert_q30(struct tgp_job *job, uint32_t count)
{
	const int64_t lim = (int64_t)1 << 29;
	for (uint32_t k = job->i; k < job->i + count; k++) {
		const int16_t *s = job->samples + (uint32_t)job->index[k] * job->stride;
		const int64_t ux = q24_of(job, (int64_t)s[0] * 1000 - job->origin_x_um);
		const int64_t uy = q24_of(job, (int64_t)s[1] * 1000 - job->origin_y_um);
		if (ux >= lim || ux <= -lim || uy >= lim || uy <= -lim) {
			return FW_ERR_INVALID_ARG;
		}
		job->u30[2u * k] = (int32_t)ux;
		job->u30[2u * k + 1u] = (int32_t)uy;
		job->y30[k] = (int32_t)s[job->value_index] * (1 << 15); /* |v| < 2^15: exact Q30 */
	}
	return FW_OK;
}

/* Rows of alpha = L^-T z (Q30 factor, z in Q(30 - h_z)), alpha into y30. */
static uint32_t back_rows_q30(struct tgp_job *job, uint32_t rows)
{
	const uint32_t n = job->n;
	const struct gp_model *m = &job->model;
	uint32_t macs = 0;
	for (uint32_t r = job->i; r < job->i + rows; r++) {
		const uint32_t i = n - 1u - r;
		/* modulo 2^64: the partial sums may wrap, the result z_i - L_ii alpha_i fits */
		uint64_t s = 0;
		for (uint32_t k = i + 1u; k < n; k++) {
			s += (uint64_t)gp_mul_s64(m->chol[k * (k + 1u) / 2u + i], job->y30[k]);
		}
		/* z: Q(30 - h_z) -> Q(60 - h_alpha) */
		const uint64_t zi = (uint64_t)m->z[i] << (30 - job->h_alpha + job->h_z);
		job->y30[i] = gp_div_pivot((int64_t)(zi - s), m->inv_mant[i], m->inv_exp[i]);
		job->vmax_bits = max_bits(job->vmax_bits, job->y30[i]);
		macs += n - 1u - i;
	}
	return macs;
}

/* exp(-(grid - u)^2 / (2 l^2)) rho in Q30 for a grid coordinate in Q24 (rho_q30: 2^30 for 1). */
static int32_t factor_q30(int32_t grid_q24, int32_t u, int32_t rho_q30)
{
	const int64_t d = (int64_t)grid_q24 - u;
	if (d >= ((int64_t)1 << 30) || d <= -((int64_t)1 << 30)) {
		return 0; /* beyond 64 length scales */
	}
	return gp_kernel_q30((uint64_t)gp_mul_s64((int32_t)d, (int32_t)d), rho_q30);
}

/* The Q30 path's step (phases TGP_Q30_*). */
static int32_t step_q30(struct tgp_job *job, struct work_budget *budget)
{
	const uint32_t n = job->n;
	while (job->phase != TGP_DONE) {
		uint32_t units;
		uint32_t macs;
		int32_t st;
		switch (job->phase) {
		case TGP_Q30_CONVERT:
			units = cost_affordable_units(budget, COST_TGP_Q30_CONVERT, 0u, n - job->i);
			if (units == 0u) {
				return FW_ERR_BUSY;
			}
			st = convert_q30(job, units);
			cost_charge(budget, COST_TGP_Q30_CONVERT, units, 0u);
			if (st != FW_OK) {
				return job_fail(job, st);
			}
			job->i += units;
			if (job->i == n) {
				st = gp_factor_begin(&job->factor, &job->model, job->arena, &job->fx, job->u30,
						     job->y30, gp_z_headroom(n, job->fx.eps), n);
				if (st != FW_OK) {
					return job_fail(job, st);
				}
				job->phase = TGP_Q30_FACTOR;
			}
			break;
		case TGP_Q30_FACTOR: {
			st = gp_factor_step(&job->factor, &job->model, job->arena, budget);
			if (st == FW_ERR_BUSY) {
				return st;
			}
			if (st != FW_OK) {
				return job_fail(job, st);
			}
			/* |mean| <= |z|_2 <= sqrt(n) max |z|; alpha's first bound |z|_2 / sqrt(eps) */
			uint32_t zb = 0;
			for (uint32_t k = 0; k < n; k++) {
				zb = max_bits(zb, job->model.z[k]);
			}
			job->h_z = job->model.z_headroom;
			job->h_mean = (int32_t)zb - 30 + job->h_z + NORM_BITS;
			job->h_mean = job->h_mean < 1 ? 1 : job->h_mean;
			/* eps_bits: bits of eps in Q32, so 1 / sqrt(eps) <= 2^((33 - eps_bits) / 2) */
			job->h_alpha = job->h_mean + (int32_t)((33u - job->eps_bits + 1u) / 2u) + 1;
			job->h_alpha = job->h_alpha > 30 + job->h_z ? 30 + job->h_z : job->h_alpha;
			job->i = 0u;
			job->pass = 1u;
			job->vmax_bits = 0u;
			job->phase = TGP_Q30_BACK;
			break;
		}
		case TGP_Q30_BACK: {
			units = cost_affordable_rows(budget, COST_TGP_Q30_BACK, job->i, n - job->i);
			if (units == 0u) {
				return FW_ERR_BUSY;
			}
			macs = back_rows_q30(job, units);
			cost_charge(budget, COST_TGP_Q30_BACK, units, macs);
			job->i += units;
			if (job->i < n) {
				break;
			}
			job->i = 0u;
			/* the sums wrap (above): alpha needs its own bits and one more */
			const int32_t h2 = (int32_t)job->vmax_bits - 30 + job->h_alpha + 1;
			if (job->pass == 1u && h2 < job->h_alpha) {
				/* z is still in the model: again, tighter; the mean (up to n |alpha|) and
				 * its sums must still fit: |mean| 2^(60 - h_alpha) < 2^59 */
				job->h_alpha = h2 > job->h_mean + 1 ? h2 : job->h_mean + 1;
				job->pass = 2u;
				job->vmax_bits = 0u;
				break;
			}
			job->phase = TGP_Q30_FACTORS;
			break;
		}
		case TGP_Q30_FACTORS: {
			if (job->ex30 == NULL) {
				void *p[3] = {NULL, NULL, NULL};
				const uint32_t sizes[3] = {4u * job->na * n, 4u * n, 8u * job->na * job->nb};
				arena_release(job->arena, job->mark_factor); /* alpha stays, in y30 */
				for (uint32_t k = 0; k < 3; k++) {
					st = arena_alloc(job->arena, sizes[k], 8u, &p[k]);
					if (st != FW_OK) {
						return job_fail(job, st);
					}
				}
				job->ex30 = (int32_t *)p[0];
				job->beta30 = (int32_t *)p[1];
				job->mean = (int64_t *)p[2];
			}
			const uint32_t total = job->na * n;
			units = cost_affordable_units(budget, COST_TGP_Q30_FACTORS, 0u, total - job->i);
			if (units == 0u) {
				return FW_ERR_BUSY;
			}
			for (uint32_t k = job->i; k < job->i + units; k++) {
				const uint32_t a = k / n;
				const uint32_t pt = k - a * n;
				job->ex30[k] = factor_q30(job->grid_x_q24[a], job->u30[2u * pt], 1 << 30);
			}
			cost_charge(budget, COST_TGP_Q30_FACTORS, units, 0u);
			job->i += units;
			if (job->i == total) {
				job->i = 0u;
				job->j = 0u;
				job->phase = TGP_Q30_BETA;
			}
			break;
		}
		case TGP_Q30_BETA: {
			units = cost_affordable_units(budget, COST_TGP_Q30_BETA, 0u, n - job->i);
			if (units == 0u) {
				return FW_ERR_BUSY;
			}
			const uint32_t b = job->j;
			for (uint32_t k = job->i; k < job->i + units; k++) {
				const int32_t ey = factor_q30(job->grid_y_q24[b], job->u30[2u * k + 1u],
							      job->fx.rho_q30);
				/* Q30 x Q(30 - h_alpha) -> Q(30 - h_alpha) */
				const int64_t p = gp_mul_s64(ey, job->y30[k]);
				job->beta30[k] = (int32_t)((p + ((int64_t)1 << 29)) >> 30);
			}
			cost_charge(budget, COST_TGP_Q30_BETA, units, 0u);
			job->i += units;
			if (job->i == n) {
				job->i = 0u;
				job->phase = TGP_Q30_MEAN;
			}
			break;
		}
		default: { /* TGP_Q30_MEAN */
			units = cost_affordable_units(budget, COST_TGP_Q30_MEAN, 256u * n, job->na - job->i);
			if (units == 0u) {
				return FW_ERR_BUSY;
			}
			const uint32_t b = job->j;
			for (uint32_t a = job->i; a < job->i + units; a++) {
				/* Q30 x Q(30 - h_alpha) -> Q(60 - h_alpha), modulo 2^64: the terms may be
				 * far larger than the mean they cancel to, which fits (|mean| <= 2^h_mean) */
				const int32_t *ex = &job->ex30[a * n];
				uint64_t sum = 0;
				for (uint32_t k = 0; k < n; k++) {
					sum += (uint64_t)gp_mul_s64(ex[k], job->beta30[k]);
				}
				job->mean[a * job->nb + b] = (int64_t)sum >> 2; /* Q(58 - h_alpha) */
			}
			cost_charge(budget, COST_TGP_Q30_MEAN, units, units * n);
			job->i += units;
			if (job->i < job->na) {
				break;
			}
			job->i = 0u;
			job->j++;
			if (job->j < job->nb) {
				job->phase = TGP_Q30_BETA;
				break;
			}
			/* y = value 2^value_exp = y_q30 2^(value_exp + 15 - 30); mean_q in Q(58 - h_alpha) */
			job->mean_exp = job->value_exp + 15 - 58 + job->h_alpha;
			job->phase = TGP_DONE;
			job->status = FW_OK;
			break;
		}
		}
	}
	return job->status;
}

int32_t tgp_job_step(struct tgp_job *job, struct work_budget *budget)
{
	if (job == NULL || budget == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (job->phase == TGP_IDLE) {
		return FW_ERR_STATE;
	}
	if (job->phase >= TGP_Q30_CONVERT && job->phase < TGP_DONE) {
		return step_q30(job, budget);
	}
	const uint32_t n = job->n;
	while (job->phase != TGP_DONE) {
		uint32_t units;
		uint32_t macs;
		int32_t st;
		switch (job->phase) {
		case TGP_SETUP: {
			const int q30 = !job->wide && n != 0u;
			const uint32_t kind = q30 ? COST_TGP_Q30_SETUP : COST_TGP_SETUP;
			const uint32_t units = q30 ? job->na + job->nb : 1u;
			if (!cost_affords(budget, kind, units, 0u)) {
				return FW_ERR_BUSY;
			}
			st = derive(job);
			if (st == FW_OK) {
				st = q30 ? setup_q30(job) : setup(job);
			}
			cost_charge(budget, kind, units, 0u);
			if (st != FW_OK) {
				return job_fail(job, st);
			}
			job->i = 0u;
			if (n == 0u) {
				job->phase = TGP_FACTORS; /* the prior: zeros */
			} else if (!job->wide) {
				job->phase = TGP_Q30_CONVERT;
				return step_q30(job, budget);
			} else {
				job->phase = TGP_CONVERT;
			}
			break;
		}
		case TGP_CONVERT:
			units = cost_affordable_units(budget, COST_TGP_CONVERT, 0u, n - job->i);
			if (units == 0u) {
				return FW_ERR_BUSY;
			}
			st = convert(job, units);
			cost_charge(budget, COST_TGP_CONVERT, units, 0u);
			if (st != FW_OK) {
				return job_fail(job, st);
			}
			job->i += units;
			if (job->i == n) {
				job->i = 0u;
				job->j = 0u;
				job->phase = TGP_CHOL;
			}
			break;
		case TGP_CHOL:
			if (job->j < job->i) {
				units = cost_affordable_rows(budget, COST_TGP_CHOL_COLUMNS, job->j,
							     job->i - job->j);
				if (units == 0u) {
					return FW_ERR_BUSY;
				}
				macs = chol_columns(job, job->i, job->j, units);
				job->j += units;
				cost_charge(budget, COST_TGP_CHOL_COLUMNS, units, macs);
				break;
			}
			if (!cost_affords(budget, COST_TGP_CHOL_PIVOT, 1u, job->i)) {
				return FW_ERR_BUSY;
			}
			st = chol_pivot(job, job->i) ? FW_OK : FW_ERR_NUMERIC;
			cost_charge(budget, COST_TGP_CHOL_PIVOT, 1u, job->i);
			if (st != FW_OK) {
				return job_fail(job, st);
			}
			job->i++;
			job->j = 0u;
			if (job->i == n) {
				/* |z| <= sqrt(n / eps): the first pass's headroom */
				job->h_z = NORM_BITS + half_eps_bits(job) + 1;
				job->i = 0u;
				job->pass = 1u;
				job->vmax_bits = 0u;
				reload_y(job); /* convert left y in v; the factor's rows did not touch it */
				job->phase = TGP_FORWARD;
			}
			break;
		case TGP_FORWARD: {
			units = cost_affordable_rows(budget, COST_TGP_FORWARD, job->i, n - job->i);
			if (units == 0u) {
				return FW_ERR_BUSY;
			}
			/* row i reads y_i from v[i] before writing z_i there: y_q62 aliases v */
			macs = forward_rows(job, units, job->v);
			cost_charge(budget, COST_TGP_FORWARD, units, macs);
			job->i += units;
			if (job->i < n) {
				break;
			}
			job->i = 0u;
			if (job->pass == 3u) {
				/* z rebuilt for the second pass of alpha, whose headroom is set */
				job->pass = 2u;
				job->vmax_bits = 0u;
				job->phase = TGP_BACK;
				break;
			}
			/* tighten: |z| < 2^(vmax_bits - 62 + h_z); partial sums up to sqrt(n) more */
			const int32_t h2 = (int32_t)job->vmax_bits - 62 + job->h_z + NORM_BITS + 1;
			if (job->pass == 1u && h2 < job->h_z) {
				job->h_z = h2 < 1 ? 1 : h2;
				job->pass = 2u;
				job->vmax_bits = 0u;
				reload_y(job);
				break;
			}
			/* |mean| <= |z|_2 <= sqrt(n) max |z| */
			job->h_mean = (int32_t)job->vmax_bits - 62 + job->h_z + NORM_BITS;
			job->h_mean = job->h_mean < 1 ? 1 : job->h_mean;
			job->h_alpha = job->h_mean + half_eps_bits(job) + 1;
			job->pass = 1u;
			job->vmax_bits = 0u;
			job->phase = TGP_BACK;
			break;
		}
		case TGP_BACK: {
			units = cost_affordable_rows(budget, COST_TGP_BACK, job->i, n - job->i);
			if (units == 0u) {
				return FW_ERR_BUSY;
			}
			/* row n - 1 - r reads z_i from v[i] before writing alpha_i there */
			macs = back_rows(job, units, job->v);
			cost_charge(budget, COST_TGP_BACK, units, macs);
			job->i += units;
			if (job->i < n) {
				break;
			}
			job->i = 0u;
			const int32_t h2 = (int32_t)job->vmax_bits - 62 + job->h_alpha + NORM_BITS + 1;
			if (job->pass == 1u && h2 < job->h_alpha) {
				/* a second pass needs z again: the forward solve rebuilds it, then this
				 * pass runs with the tighter headroom */
				job->h_alpha = h2 > job->h_mean ? h2 : job->h_mean; /* the mean's sum must fit */
				job->pass = 3u; /* forward (z), then back pass 2 */
				job->vmax_bits = 0u;
				reload_y(job);
				job->phase = TGP_FORWARD;
				break;
			}
			job->phase = TGP_FACTORS;
			break;
		}
		case TGP_FACTORS: {
			if (job->i == 0u && job->ex == NULL) {
				/* the factor is no longer needed: give it back, take the grid's arrays */
				void *p[3] = {NULL, NULL, NULL};
				const uint32_t sizes[3] = {8u * job->na * (n ? n : 1u), 8u * (n ? n : 1u),
							   8u * job->na * job->nb};
				arena_release(job->arena, n != 0u ? job->mark_factor : job->mark);
				for (uint32_t k = 0; k < 3; k++) {
					st = arena_alloc(job->arena, sizes[k], 8u, &p[k]);
					if (st != FW_OK) {
						return job_fail(job, st);
					}
				}
				job->chol = NULL;
				job->inv = NULL;
				job->bits = NULL;
				job->ex = (int64_t *)p[0];
				job->beta = (int64_t *)p[1];
				job->mean = (int64_t *)p[2];
				if (n == 0u) {
					for (uint32_t k = 0; k < job->na * job->nb; k++) {
						job->mean[k] = 0;
					}
					job->mean_exp = 0;
					job->phase = TGP_DONE;
					job->status = FW_OK;
					break;
				}
			}
			const uint32_t total = job->na * n;
			units = cost_affordable_units(budget, COST_TGP_FACTORS, 0u, total - job->i);
			if (units == 0u) {
				return FW_ERR_BUSY;
			}
			for (uint32_t k = job->i; k < job->i + units; k++) {
				const uint32_t a = k / n;
				const uint32_t pt = k - a * n;
				job->ex[k] = factor(job, job->grid_x_um[a], job->origin_x_um, job->u[2u * pt]);
			}
			cost_charge(budget, COST_TGP_FACTORS, units, 0u);
			job->i += units;
			if (job->i == total) {
				job->i = 0u; /* point */
				job->j = 0u; /* column b */
				job->phase = TGP_BETA;
			}
			break;
		}
		case TGP_BETA: {
			units = cost_affordable_units(budget, COST_TGP_BETA, 0u, n - job->i);
			if (units == 0u) {
				return FW_ERR_BUSY;
			}
			const uint32_t b = job->j;
			for (uint32_t k = job->i; k < job->i + units; k++) {
				const int64_t ey = factor(job, job->grid_y_um[b], job->origin_y_um,
							  job->u[2u * k + 1u]);
				const int64_t w = w128_mul_q62(ey, job->rho_q62);
				/* Q62 x Q(62 - h_alpha) -> Q(58 - h_alpha): four bits for the sums */
				job->beta[k] = w128_round_shift_i64(w128_mul_s64(w, job->v[k]), 66u);
			}
			cost_charge(budget, COST_TGP_BETA, units, 0u);
			job->i += units;
			if (job->i == n) {
				job->i = 0u; /* abscissa a */
				job->phase = TGP_MEAN;
			}
			break;
		}
		default: { /* TGP_MEAN */
			units = cost_affordable_units(budget, COST_TGP_MEAN, 256u * n, job->na - job->i);
			if (units == 0u) {
				return FW_ERR_BUSY;
			}
			const uint32_t b = job->j;
			/* sum in Q(120 - h_alpha); the mean out in Q(58 - h_mean) */
			const int32_t s = 62 - job->h_alpha + job->h_mean;
			for (uint32_t a = job->i; a < job->i + units; a++) {
				const struct w128 m = dot(&job->ex[a * n], job->beta, n);
				job->mean[a * job->nb + b] = (s > 0) ? w128_round_shift_i64(m, (uint32_t)s)
								     : (int64_t)w128_shl(m, (uint32_t)(-s)).lo;
			}
			cost_charge(budget, COST_TGP_MEAN, units, units * n);
			job->i += units;
			if (job->i < job->na) {
				break;
			}
			job->i = 0u;
			job->j++;
			if (job->j < job->nb) {
				job->phase = TGP_BETA;
				break;
			}
			/* y = value 2^value_exp = y_scaled 2^(value_exp + 15); mean_q = mean 2^(58 - h_mean) */
			job->mean_exp = job->value_exp + 15 - 58 + job->h_mean;
			job->phase = TGP_DONE;
			job->status = FW_OK;
			break;
		}
		}
	}
	return job->status;
}

int32_t tgp_job_finish(const struct tgp_job *job, const int64_t **mean, int32_t *mean_exp)
{
	if (job == NULL || mean == NULL || mean_exp == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (job->phase != TGP_DONE) {
		return FW_ERR_STATE;
	}
	if (job->status == FW_OK) {
		*mean = job->mean;
		*mean_exp = job->mean_exp;
	}
	return job->status;
}

int32_t tgp_job_release(struct tgp_job *job)
{
	if (job == NULL || job->arena == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	return arena_release(job->arena, job->mark);
}
