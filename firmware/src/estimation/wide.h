/*
 * Internal to the estimation: exact 128-bit integer arithmetic for the tile GP's Q62 fixed
 * point (swarmfw/tile_gp.h), in two 64-bit words, portable C (the 32-bit target has no
 * __int128). Products are exact (four 32 x 32 -> 64 partial products, each from the GP's
 * 16-bit halves on ARMv6-M, gp_internal.h), so host and target compute the same bits.
 */
#ifndef SWARMFW_ESTIMATION_WIDE_H
#define SWARMFW_ESTIMATION_WIDE_H

#include <stdint.h>

#include "gp/gp_internal.h"

/* A two's complement 128-bit integer. */
struct w128 {
	uint64_t lo;
	uint64_t hi;
};

static inline __attribute__((always_inline)) struct w128 w128_of_i64(int64_t v)
{
	struct w128 r = {(uint64_t)v, v < 0 ? UINT64_MAX : 0u};
	return r;
}

static inline __attribute__((always_inline)) int w128_negative(struct w128 a)
{
	return (int64_t)a.hi < 0;
}

static inline __attribute__((always_inline)) struct w128 w128_add(struct w128 a, struct w128 b)
{
	struct w128 r;
	r.lo = a.lo + b.lo;
	r.hi = a.hi + b.hi + (r.lo < a.lo ? 1u : 0u);
	return r;
}

static inline __attribute__((always_inline)) struct w128 w128_sub(struct w128 a, struct w128 b)
{
	struct w128 r;
	r.lo = a.lo - b.lo;
	r.hi = a.hi - b.hi - (a.lo < b.lo ? 1u : 0u);
	return r;
}

static inline __attribute__((always_inline)) struct w128 w128_neg(struct w128 a)
{
	struct w128 zero = {0u, 0u};
	return w128_sub(zero, a);
}

/* a b for unsigned 64-bit a, b: exact. */
static inline __attribute__((always_inline)) struct w128 w128_mul_u64(uint64_t a, uint64_t b)
{
	const uint32_t a0 = (uint32_t)a;
	const uint32_t a1 = (uint32_t)(a >> 32);
	const uint32_t b0 = (uint32_t)b;
	const uint32_t b1 = (uint32_t)(b >> 32);
	const uint64_t p00 = gp_mul_u64(a0, b0);
	const uint64_t p01 = gp_mul_u64(a0, b1);
	const uint64_t p10 = gp_mul_u64(a1, b0);
	const uint64_t p11 = gp_mul_u64(a1, b1);
	const uint64_t mid = (p00 >> 32) + (uint32_t)p01 + (uint32_t)p10; /* < 3 2^32 */
	struct w128 r;
	r.lo = (mid << 32) | (uint32_t)p00;
	r.hi = p11 + (p01 >> 32) + (p10 >> 32) + (mid >> 32);
	return r;
}

/* a b for signed 64-bit a, b: exact (INT64_MIN included). */
static inline __attribute__((always_inline)) struct w128 w128_mul_s64(int64_t a, int64_t b)
{
	const uint64_t ua = a < 0 ? 0u - (uint64_t)a : (uint64_t)a;
	const uint64_t ub = b < 0 ? 0u - (uint64_t)b : (uint64_t)b;
	struct w128 p = w128_mul_u64(ua, ub);
	return ((a < 0) != (b < 0)) ? w128_neg(p) : p;
}

/* a >> s, arithmetic, 0 <= s < 128. */
static inline __attribute__((always_inline)) struct w128 w128_sar(struct w128 a, uint32_t s)
{
	struct w128 r;
	if (s == 0u) {
		return a;
	}
	if (s >= 64u) {
		r.lo = (uint64_t)((int64_t)a.hi >> (s - 64u));
		r.hi = (int64_t)a.hi < 0 ? UINT64_MAX : 0u;
		return r;
	}
	r.lo = (a.lo >> s) | (a.hi << (64u - s));
	r.hi = (uint64_t)((int64_t)a.hi >> s);
	return r;
}

/* a << s, 0 <= s < 128 (bits shifted out are lost). */
static inline __attribute__((always_inline)) struct w128 w128_shl(struct w128 a, uint32_t s)
{
	struct w128 r;
	if (s == 0u) {
		return a;
	}
	if (s >= 64u) {
		r.hi = a.lo << (s - 64u);
		r.lo = 0u;
		return r;
	}
	r.hi = (a.hi << s) | (a.lo >> (64u - s));
	r.lo = a.lo << s;
	return r;
}

/* round(a / 2^s) as int64, 1 <= s < 128: the caller guarantees that it fits. */
static inline __attribute__((always_inline)) int64_t w128_round_shift_i64(struct w128 a, uint32_t s)
{
	struct w128 half = w128_shl(w128_of_i64(1), s - 1u);
	return (int64_t)w128_sar(w128_add(a, half), s).lo;
}

/* Q62 x Q62 -> Q62, rounded: both |a|, |b| <= 2^62 (values in [-1, 1]). */
static inline __attribute__((always_inline)) int64_t w128_mul_q62(int64_t a, int64_t b)
{
	struct w128 p = w128_add(w128_mul_s64(a, b), w128_shl(w128_of_i64(1), 61));
	return (int64_t)((p.lo >> 62) | (p.hi << 2));
}

/* Bits of w (0 for 0): 1 + floor(log2 w), by halving (no loop over the bits). */
static inline __attribute__((always_inline)) uint32_t wide_bits_u32(uint32_t w)
{
	uint32_t n = 0;
	if (w >= (1u << 16)) {
		n += 16u;
		w >>= 16;
	}
	if (w >= (1u << 8)) {
		n += 8u;
		w >>= 8;
	}
	if (w >= (1u << 4)) {
		n += 4u;
		w >>= 4;
	}
	if (w >= (1u << 2)) {
		n += 2u;
		w >>= 2;
	}
	if (w >= 2u) {
		n += 1u;
		w >>= 1;
	}
	return n + w;
}

static inline __attribute__((always_inline)) uint32_t wide_bits_u64(uint64_t w)
{
	const uint32_t hi = (uint32_t)(w >> 32);
	return hi != 0u ? 32u + wide_bits_u32(hi) : wide_bits_u32((uint32_t)w);
}

/* Bits of |a| (0 for 0): 1 + floor(log2 |a|). */
static inline uint32_t w128_bits(struct w128 a)
{
	if (w128_negative(a)) {
		a = w128_neg(a);
	}
	return a.hi != 0u ? 64u + wide_bits_u64(a.hi) : wide_bits_u64(a.lo);
}

/* Bits of |v| for an int64 (0 for 0). */
static inline uint32_t wide_bits_i64(int64_t v)
{
	return wide_bits_u64(v < 0 ? 0u - (uint64_t)v : (uint64_t)v);
}

#endif /* SWARMFW_ESTIMATION_WIDE_H */
