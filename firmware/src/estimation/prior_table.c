/*
 * The intact mode shapes from storage (see swarmfw/prior_table.h).
 */
#include "swarmfw/prior_table.h"

#include <stddef.h>
#include <string.h>

#include "estimation/est_float.h"
#include "swarmfw/cost_model.h"
#include "swarmfw/status.h"

/* Bytes of storage read per slice of the CRC check. */
#define CHECK_CHUNK_BYTES 64u
/* Bytes of the header the CRC covers (up to the CRC itself). */
#define CRC_HEADER_BYTES 72u
#define WORDS_OFFSET PRIOR_TABLE_HEADER_BYTES

static uint32_t get_u16(const uint8_t *p)
{
	return (uint32_t)p[0] | ((uint32_t)p[1] << 8);
}

static uint32_t get_u32(const uint8_t *p)
{
	return get_u16(p) | (get_u16(p + 2) << 16);
}

int32_t prior_table_open(struct prior_table *t, const uint8_t *header, uint32_t len)
{
	struct prior_table p;
	uint32_t weights = 0;

	if (t == NULL || header == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (len < 8u || get_u32(header) != PRIOR_TABLE_MAGIC) {
		return FW_ERR_NOT_FOUND;
	}
	if (header[4] != PRIOR_TABLE_VERSION || header[7] != PRIOR_TABLE_HEADER_BYTES ||
	    len < PRIOR_TABLE_HEADER_BYTES) {
		return FW_ERR_NOT_SUPPORTED;
	}
	memset(&p, 0, sizeof p);
	p.modes = header[5];
	p.quadrant = (header[6] & PRIOR_TABLE_QUADRANT) != 0u ? 1u : 0u;
	p.steps_x = get_u16(header + 8);
	p.steps_y = get_u16(header + 10);
	p.spacing_um = get_u32(header + 12);
	p.plate_x_um = get_u32(header + 16);
	p.plate_y_um = get_u32(header + 20);
	p.cells_x = get_u16(header + 24);
	p.cells_y = get_u16(header + 26);
	for (uint32_t m = 0; m < BANDS_MAX; m++) {
		p.freq_mhz[m] = get_u32(header + 28 + 4 * m);
		p.weight_q15[m] = get_u16(header + 44 + 2 * m);
		const uint32_t bits = get_u32(header + 52 + 4 * m);
		memcpy(&p.scale[m], &bits, sizeof p.scale[m]);
	}
	p.words_bytes = get_u32(header + 68);
	p.crc32 = get_u32(header + 72);
	if (p.modes == 0u || p.modes > BANDS_MAX || (header[6] & ~PRIOR_TABLE_QUADRANT) != 0u ||
	    get_u32(header + 76) != 0u || p.spacing_um == 0u || p.steps_x < 2u || p.steps_y < 2u ||
	    p.steps_x > PRIOR_TABLE_STEPS_MAX || p.steps_y > PRIOR_TABLE_STEPS_MAX ||
	    p.cells_x == 0u || p.cells_y == 0u || p.cells_x > PRIOR_TABLE_CELLS_MAX ||
	    p.cells_y > PRIOR_TABLE_CELLS_MAX || p.plate_x_um == 0u || p.plate_y_um == 0u ||
	    p.plate_x_um > 100000000u || p.plate_y_um > 100000000u) {
		return FW_ERR_CONFIG;
	}
	/* the grid covers the plate (or its quadrant) in whole steps */
	const uint64_t ex = (uint64_t)p.steps_x * p.spacing_um;
	const uint64_t ey = (uint64_t)p.steps_y * p.spacing_um;
	const uint64_t want_x = p.quadrant ? p.plate_x_um / 2u : p.plate_x_um;
	const uint64_t want_y = p.quadrant ? p.plate_y_um / 2u : p.plate_y_um;
	if (ex != want_x || ey != want_y || (p.quadrant && ((p.plate_x_um | p.plate_y_um) & 1u))) {
		return FW_ERR_CONFIG;
	}
	p.extent_x_um = (uint32_t)ex;
	p.extent_y_um = (uint32_t)ey;
	const uint64_t words = 2ull * p.modes * (p.steps_x + 3u) * (p.steps_y + 3u);
	if (words != p.words_bytes || WORDS_OFFSET + words > FW_NVM_STORAGE_BYTES) {
		return FW_ERR_CONFIG;
	}
	for (uint32_t m = 0; m < BANDS_MAX; m++) {
		if (m < p.modes) {
			weights += p.weight_q15[m];
			if (!est_isfinite(p.scale[m]) || !(p.scale[m] > 0.0f) || p.freq_mhz[m] == 0u) {
				return FW_ERR_CONFIG;
			}
		} else if (p.weight_q15[m] != 0u || p.freq_mhz[m] != 0u) {
			return FW_ERR_CONFIG;
		}
	}
	if (weights == 0u) {
		return FW_ERR_CONFIG;
	}
	*t = p;
	return FW_OK;
}

int32_t prior_table_check_modes(const struct prior_table *t, uint32_t count,
				const uint32_t *centre_mhz, const uint32_t *width_mhz)
{
	if (t == NULL || centre_mhz == NULL || width_mhz == NULL || count != t->modes) {
		return FW_ERR_CONFIG;
	}
	for (uint32_t m = 0; m < count; m++) {
		const uint64_t f2 = 2ull * t->freq_mhz[m];
		const uint64_t c2 = 2ull * centre_mhz[m];
		const uint64_t d = f2 > c2 ? f2 - c2 : c2 - f2;
		if (d > width_mhz[m]) {
			return FW_ERR_CONFIG;
		}
	}
	return FW_OK;
}

uint32_t prior_table_crc32(uint32_t crc, const uint8_t *data, uint32_t len)
{
	crc = ~crc;
	for (uint32_t k = 0; k < len; k++) {
		crc ^= data[k];
		for (int b = 0; b < 8; b++) {
			crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
		}
	}
	return ~crc;
}

int32_t prior_table_check_job_begin(struct prior_table_check_job *job, const struct prior_table *t,
				    const struct hal *hal)
{
	if (job == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	job->phase = 0u;
	if (t == NULL || hal == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	*job = (struct prior_table_check_job){.table = t, .hal = hal, .pos = 0u, .crc = 0u,
					      .phase = 1u, .status = FW_ERR_BUSY};
	return FW_OK;
}

int32_t prior_table_check_job_step(struct prior_table_check_job *job, struct work_budget *budget)
{
	uint8_t chunk[CHECK_CHUNK_BYTES];

	if (job == NULL || budget == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (job->phase == 0u) {
		return FW_ERR_STATE;
	}
	/* the bytes covered: the header up to the CRC, then the words */
	const uint32_t total = CRC_HEADER_BYTES + job->table->words_bytes;
	while (job->phase == 1u) {
		if (job->pos == total) {
			job->phase = 2u;
			job->status = (job->crc == job->table->crc32) ? FW_OK : FW_ERR_CONFIG;
			break;
		}
		uint32_t n = total - job->pos;
		n = n > CHECK_CHUNK_BYTES ? CHECK_CHUNK_BYTES : n;
		if (job->pos < CRC_HEADER_BYTES && job->pos + n > CRC_HEADER_BYTES) {
			n = CRC_HEADER_BYTES - job->pos; /* the chunk ends at the CRC */
		}
		if (!cost_affords(budget, COST_PRIOR_CRC, n, 0u)) {
			return FW_ERR_BUSY;
		}
		const uint32_t at = job->pos < CRC_HEADER_BYTES ? job->pos
								 : job->pos + (WORDS_OFFSET - CRC_HEADER_BYTES);
		const int32_t st = hal_nvm_read(job->hal, at, chunk, n);
		if (st == FW_OK) {
			job->crc = prior_table_crc32(job->crc, chunk, n);
		}
		cost_charge(budget, COST_PRIOR_CRC, n, 0u);
		if (st != FW_OK) {
			job->phase = 2u;
			job->status = st;
			break;
		}
		job->pos += n;
	}
	return job->status;
}

/* Catmull-Rom weights of nodes -1, 0, 1, 2 for the fraction t (Q30, 0..2^30), Q30. */
static void catmull_rom_q30(int64_t t, int64_t w[4])
{
	const int64_t t2 = (t * t) >> 30;
	const int64_t t3 = (t2 * t) >> 30;
	/* -t^3/2 + t^2 - t/2, 3t^3/2 - 5t^2/2 + 1, -3t^3/2 + 2t^2 + t/2, t^3/2 - t^2/2 */
	w[0] = (-t3 + 2 * t2 - t) / 2;
	w[1] = (3 * t3 - 5 * t2 + 2 * ((int64_t)1 << 30)) / 2;
	w[2] = (-3 * t3 + 4 * t2 + t) / 2;
	w[3] = (t3 - t2) / 2;
}

/* The node index (with the ghost ring at 0) and the fraction of coordinate c, as the host's
 * reader does: u = c / spacing + 1, i = clamp(floor(u), 1, steps), t = u - i. */
static void node_of(uint32_t c, uint32_t spacing, uint32_t steps, uint32_t *i, int64_t *t_q30)
{
	const uint64_t u = (uint64_t)c + spacing; /* (c / spacing + 1) spacing */
	uint64_t k = u / spacing;
	k = k < 1u ? 1u : (k > steps ? steps : k);
	const uint64_t rest = u - k * spacing; /* 0..spacing (at the far edge) */
	*i = (uint32_t)k;
	*t_q30 = (int64_t)((rest << 30) / spacing);
}

/* Mirror into the quadrant, clamp to the extent. */
static uint32_t fold(int32_t c, uint32_t plate, uint32_t extent, uint32_t quadrant)
{
	int64_t v = c < 0 ? 0 : c;
	v = v > (int64_t)plate ? (int64_t)plate : v;
	if (quadrant && v > (int64_t)plate - v) {
		v = (int64_t)plate - v;
	}
	return (uint32_t)(v > (int64_t)extent ? (int64_t)extent : v);
}

int32_t prior_table_values(const struct prior_table *t, const struct hal *hal, int32_t x_um,
			   int32_t y_um, int32_t *out)
{
	int16_t row[4 * BANDS_MAX];
	uint8_t raw[8 * BANDS_MAX];
	int64_t wx[4];
	int64_t wy[4];
	int64_t acc[BANDS_MAX] = {0, 0, 0, 0};
	uint32_t i;
	uint32_t j;
	int64_t tx;
	int64_t ty;

	if (t == NULL || hal == NULL || out == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	const uint32_t m = t->modes;
	node_of(fold(x_um, t->plate_x_um, t->extent_x_um, t->quadrant), t->spacing_um, t->steps_x,
		&i, &tx);
	node_of(fold(y_um, t->plate_y_um, t->extent_y_um, t->quadrant), t->spacing_um, t->steps_y,
		&j, &ty);
	catmull_rom_q30(tx, wx);
	catmull_rom_q30(ty, wy);
	const uint32_t ny = t->steps_y + 3u;
	for (uint32_t a = 0; a < 4u; a++) {
		/* nodes (i - 1 + a, j - 1 .. j + 2): 4 M consecutive words */
		const uint32_t first = (((i - 1u + a) * ny) + (j - 1u)) * m;
		const int32_t st = hal_nvm_read(hal, WORDS_OFFSET + 2u * first, raw, 8u * m);
		if (st != FW_OK) {
			return st;
		}
		for (uint32_t k = 0; k < 4u * m; k++) {
			row[k] = (int16_t)(uint16_t)get_u16(&raw[2u * k]);
		}
		for (uint32_t mm = 0; mm < m; mm++) {
			int64_t r = 0; /* Q30 word units, |r| < 2^47 */
			for (uint32_t b = 0; b < 4u; b++) {
				r += wy[b] * row[b * m + mm];
			}
			acc[mm] += wx[a] * (r >> 16); /* Q30 x Q14 -> Q44 */
		}
	}
	for (uint32_t mm = 0; mm < m; mm++) {
		const int64_t half = (int64_t)1 << (43 - PRIOR_TABLE_VALUE_FRAC_BITS);
		out[mm] = (int32_t)((acc[mm] + half) >> (44 - PRIOR_TABLE_VALUE_FRAC_BITS));
	}
	return FW_OK;
}
