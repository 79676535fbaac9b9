/*
 * Entry points of kernels.elf, the on-target cost benchmark of the pipeline kernels.
 *
 * Target only (never part of the host library or of swarmfw.elf). host/target_cost.py loads
 * kernels.elf into the unicorn CPU emulator, writes an argument block and the data into SRAM,
 * and calls one entry with r0 = the block's address; the entry returns to the caller's dummy
 * address, and the harness reads the results back from the block. All fields are 4 bytes wide
 * (pointers are 32-bit on the target), so the harness packs the blocks as plain little-endian
 * words in declaration order. Each step of a resumable job is an entry of its own, so that
 * the harness measures the cycles of every step (and, with a hook on cost_charge, of every
 * slice: tools/fit_cost_model.py).
 */
#ifndef SWARMFW_KERNEL_BENCH_ENTRY_H
#define SWARMFW_KERNEL_BENCH_ENTRY_H

#include <stdint.h>

#include "core/devices.h"
#include "core/irq.h"
#include "swarmfw/arena.h"
#include "swarmfw/bands.h"
#include "swarmfw/damage_map.h"
#include "swarmfw/fft.h"
#include "swarmfw/gp.h"
#include "swarmfw/mean.h"
#include "swarmfw/modal.h"
#include "swarmfw/mode_samples.h"
#include "swarmfw/prior_table.h"
#include "swarmfw/tile_gp.h"
#include "swarmfw/window.h"

/* Remove the mean of buf[0..n-1] in place. */
struct bench_mean_args {
	int16_t *buf;
	uint32_t n;
	int32_t mean;   /* out */
	int32_t status; /* out */
};

/* dsp_hann_init_q15 / dsp_rfft_init_q15 of length n into *plan (their cost on its own). */
struct bench_init_args {
	void *plan;
	uint32_t n;
	int32_t status; /* out */
};

/* Window a record of n_samples in buf, zero-pad it to nfft. */
struct bench_window_args {
	int16_t *buf;
	uint32_t n_samples;
	uint32_t nfft;
	int32_t block_exp; /* in/out */
	int32_t status;    /* out */
};

/* Real FFT of buf (nfft samples) in place. */
struct bench_rfft_args {
	int16_t *buf;
	uint32_t nfft;
	int32_t block_exp; /* in/out */
	int32_t status;    /* out */
};

/* Bands of the spectrum in buf into *rec. */
struct bench_bands_args {
	const int16_t *buf;
	uint32_t nfft;
	int32_t block_exp;
	const struct bands_config *cfg;
	struct bands_record *rec;
	int32_t status; /* out */
};

/* gp_fit_f32 then gp_predict_f32 at count queries (mean and var may be NULL). */
struct bench_gp_predict_args {
	const struct gp_kernel *kernel;
	void *arena_mem;
	uint32_t arena_bytes;
	const float *xy;
	const float *values;
	uint32_t n;
	float origin_x;
	float origin_y;
	const float *queries;
	uint32_t count;
	float *mean;
	float *var;
	int32_t status; /* out */
};

/* gp_select_target_f32. */
struct bench_gp_select_args {
	const struct gp_select_config *cfg;
	void *arena_mem;
	uint32_t arena_bytes;
	float xk;
	float yk;
	const float *samples;
	uint32_t n_samples;
	struct gp_target *out;
	uint32_t arena_high_water; /* out */
	int32_t status;            /* out */
};

/* ---- resumable jobs ---------------------------------------------------------------------------
 * The harness keeps each job's struct in SRAM (sizes from bench_job_sizes) and calls the job's
 * begin entry once, its step entry with a fresh budget until the status is not FW_ERR_BUSY,
 * then its finish entry: every step's cycles are measured on their own. */

/* sizeof of the structs the harness allocates, in this order. */
struct bench_job_sizes {
	uint32_t hann_job;
	uint32_t rfft_job;
	uint32_t bands_job;
	uint32_t gp_fit_job;
	uint32_t gp_predict_job;
	uint32_t gp_select_job;
	uint32_t gp_model;
	uint32_t arena;
	uint32_t bands_plan;
	uint32_t mean_job;
	uint32_t irq_pending;      /* struct fw_irq_pending (core/irq.h) */
	uint32_t irq_pending_bits; /* offsetof(struct fw_irq_pending, bits) */
	uint32_t devices;          /* struct fw_devices (core/devices.h) */
	uint32_t devices_failed;   /* offsetof(struct fw_devices, failed) */
	uint32_t devices_fault;    /* offsetof(struct fw_devices, fault) */
};

/* One step of any job: dsp_hann_job_step, ... with a budget of limit_cycles. */
struct bench_step_args {
	void *job;
	uint32_t limit_cycles;
	uint32_t used_cycles; /* out: the modelled cycles the step charged */
	int32_t status;       /* out */
};

/* The window of n_samples zero-padded to nfft (dsp_hann_init_q15 + dsp_hann_job_begin). */
struct bench_window_begin_args {
	void *job;
	int16_t *buf;
	uint32_t n_samples;
	uint32_t nfft;
	int32_t block_exp;
	int32_t status; /* out */
};

/* The real FFT of buf (dsp_rfft_init_q15 + dsp_rfft_job_begin). */
struct bench_rfft_begin_args {
	void *job;
	int16_t *buf;
	uint32_t nfft;
	int32_t block_exp;
	int32_t status; /* out */
};

/* A job's result: the exponent of the window or the FFT job. */
struct bench_exp_finish_args {
	void *job;
	int32_t block_exp; /* out */
	int32_t status;    /* out */
};

/* bands_plan_init into *plan (a robot plans its bands once, when its record starts). */
struct bench_bands_plan_args {
	struct bands_plan *plan;
	const struct bands_config *cfg;
	uint32_t nfft;
	int32_t status; /* out */
};

/* The bands of the spectrum in buf with *plan (bands_select_job_begin). */
struct bench_bands_begin_args {
	void *job;
	const struct bands_plan *plan;
	const int16_t *buf;
	int32_t block_exp;
	struct bands_record *rec;
	int32_t status; /* out */
};

/* arena_init(*arena) + gp_fit_job_begin into *model. */
struct bench_gp_fit_begin_args {
	void *job;
	struct gp_model *model;
	struct arena *arena;
	void *arena_mem;
	uint32_t arena_bytes;
	const struct gp_kernel *kernel;
	const float *xy;
	const float *values;
	uint32_t n;
	float origin_x;
	float origin_y;
	int32_t status; /* out */
};

/* gp_predict_job_begin on a fitted model. */
struct bench_gp_predict_begin_args {
	void *job;
	const struct gp_model *model;
	const float *queries;
	uint32_t count;
	float *mean;
	float *var;
	int32_t status; /* out */
};

/* arena_init(*arena) + gp_select_job_begin. */
struct bench_gp_select_begin_args {
	void *job;
	struct arena *arena;
	void *arena_mem;
	uint32_t arena_bytes;
	const struct gp_select_config *cfg;
	float xk;
	float yk;
	const float *samples;
	uint32_t n_samples;
	int32_t status; /* out */
};

/* gp_select_job_finish into *out, and the arena's high water. */
struct bench_gp_select_finish_args {
	void *job;
	struct gp_target *out;
	const struct arena *arena;
	uint32_t arena_high_water; /* out */
	int32_t status;            /* out */
};

/* The mean removal of buf[0..n-1] (dsp_mean_job_begin). */
struct bench_mean_begin_args {
	void *job;
	int16_t *buf;
	uint32_t n;
	int32_t status; /* out */
};

/* The mean job's result. */
struct bench_mean_finish_args {
	void *job;
	int32_t mean;   /* out */
	int32_t status; /* out */
};

/* The interrupt path's pending bits on the target (core/irq.c, port/samd21/irq_lock.c):
 * fw_irq_pending_set(pending, line, now_us) or bits = fw_irq_pending_take(pending). */
struct bench_irq_args {
	struct fw_irq_pending *pending;
	uint32_t line;
	uint32_t now_us_lo;
	uint32_t now_us_hi;
	uint32_t bits; /* out (take) */
};

/* fw_devices_fail(devices, device, status) (core/devices.c): the failure mark. */
struct bench_device_fail_args {
	struct fw_devices *devices;
	uint32_t device;
	int32_t status;
};

/* The status of gp_fit_job_finish / gp_predict_job_finish. */
struct bench_status_args {
	void *job;
	int32_t status; /* out */
};

void bench_job_sizes(struct bench_job_sizes *a);
void bench_mean_begin(struct bench_mean_begin_args *a);
void bench_mean_step(struct bench_step_args *a);
void bench_mean_finish(struct bench_mean_finish_args *a);
void bench_window_begin(struct bench_window_begin_args *a);
void bench_window_step(struct bench_step_args *a);
void bench_window_finish(struct bench_exp_finish_args *a);
void bench_rfft_begin(struct bench_rfft_begin_args *a);
void bench_rfft_step(struct bench_step_args *a);
void bench_rfft_finish(struct bench_exp_finish_args *a);
void bench_bands_plan(struct bench_bands_plan_args *a);
void bench_bands_begin(struct bench_bands_begin_args *a);
void bench_bands_step(struct bench_step_args *a);
void bench_gp_fit_begin(struct bench_gp_fit_begin_args *a);
void bench_gp_fit_step(struct bench_step_args *a);
void bench_gp_fit_finish(struct bench_status_args *a);
void bench_gp_predict_begin(struct bench_gp_predict_begin_args *a);
void bench_gp_predict_step(struct bench_step_args *a);
void bench_gp_predict_finish(struct bench_status_args *a);
void bench_gp_select_begin(struct bench_gp_select_begin_args *a);
void bench_gp_select_step(struct bench_step_args *a);
void bench_gp_select_finish(struct bench_gp_select_finish_args *a);

void bench_irq_set(struct bench_irq_args *a);
void bench_irq_take(struct bench_irq_args *a);
void bench_device_fail(struct bench_device_fail_args *a);

/* ---- the on-board estimation's jobs (swarmfw/modal.h, tile_gp.h, prior_table.h, damage_map.h) */

/* sizeof of the estimation's structs, in this order. */
struct bench_estimation_sizes {
	uint32_t modal_job;
	uint32_t tgp_job;
	uint32_t damage_job;
	uint32_t prior_table;
	uint32_t prior_check_job;
	uint32_t mode_samples;
	uint32_t hal;
	uint32_t damage_config;
};

/* modal_job_begin of the roving record *rec (as kept in RAM) against the packed reference
 * record at packed[0..packed_len) (as received). */
struct bench_modal_begin_args {
	void *job;
	const struct bands_record *rec;
	const uint8_t *packed;
	uint32_t packed_len;
	uint32_t rate_mhz;
	int32_t dt_us;
	int32_t status; /* out */
};

/* modal_job_finish into values[0..M) (float). */
struct bench_modal_finish_args {
	void *job;
	float *values;
	int32_t status; /* out */
};

/* arena_init(*arena) + tgp_job_begin. */
struct bench_tgp_begin_args {
	void *job;
	struct arena *arena;
	void *arena_mem;
	uint32_t arena_bytes;
	const struct tgp_kernel *kernel;
	const int16_t *samples;
	uint32_t stride;
	uint32_t value_index;
	int32_t value_exp;
	const uint16_t *index;
	uint32_t n;
	int32_t origin_x_um;
	int32_t origin_y_um;
	const int32_t *grid_x_um;
	uint32_t na;
	const int32_t *grid_y_um;
	uint32_t nb;
	int32_t status; /* out */
};

/* tgp_job_finish: the mean's exponent and its first value (the harness reads the rest). */
struct bench_tgp_finish_args {
	void *job;
	const int64_t *mean; /* out */
	int32_t mean_exp;    /* out */
	int32_t status;      /* out */
};

/* *hal reads storage from the image at `image` (an NVM stand-in in SRAM); prior_table_open of
 * its header into *table. */
struct bench_prior_open_args {
	struct hal *hal;
	const uint8_t *image;
	struct prior_table *table;
	int32_t status; /* out */
};

/* prior_table_check_job_begin. */
struct bench_prior_check_begin_args {
	void *job;
	const struct prior_table *table;
	const struct hal *hal;
	int32_t status; /* out */
};

/* mode_samples_init(*store, modes) and n samples: words[4 i .. 4 i + 3] = x_mm, y_mm, mant0,
 * mant1 (two modes), exps[i] their shared exponent. */
struct bench_store_fill_args {
	struct mode_samples *store;
	const int16_t *words;
	const int32_t *exps;
	uint32_t n;
	int32_t status; /* out */
};

/* arena_init(*arena) + damage_job_begin. */
struct bench_damage_begin_args {
	void *job;
	const struct damage_config *cfg;
	struct mode_samples *store;
	const struct prior_table *table;
	const struct hal *hal;
	struct arena *arena;
	void *arena_mem;
	uint32_t arena_bytes;
	uint8_t *flags;
	uint32_t flags_bytes;
	float *d_tile;
	uint16_t *train;
	int32_t status; /* out */
};

/* damage_job_finish into *stats. */
struct bench_damage_finish_args {
	void *job;
	struct damage_stats *stats;
	int32_t status; /* out */
};

void bench_estimation_sizes(struct bench_estimation_sizes *a);
void bench_modal_begin(struct bench_modal_begin_args *a);
void bench_modal_step(struct bench_step_args *a);
void bench_modal_finish(struct bench_modal_finish_args *a);
void bench_tgp_begin(struct bench_tgp_begin_args *a);
void bench_tgp_step(struct bench_step_args *a);
void bench_tgp_finish(struct bench_tgp_finish_args *a);
void bench_prior_open(struct bench_prior_open_args *a);
void bench_prior_check_begin(struct bench_prior_check_begin_args *a);
void bench_prior_check_step(struct bench_step_args *a);
void bench_store_fill(struct bench_store_fill_args *a);
void bench_damage_begin(struct bench_damage_begin_args *a);
void bench_damage_step(struct bench_step_args *a);
void bench_damage_finish(struct bench_damage_finish_args *a);

/* ---- one-shot functions ------------------------------------------------------------------- */
void bench_mean(struct bench_mean_args *a);
void bench_window_init(struct bench_init_args *a);
void bench_rfft_init(struct bench_init_args *a);
void bench_window(struct bench_window_args *a);
void bench_rfft(struct bench_rfft_args *a);
void bench_bands(struct bench_bands_args *a);
void bench_gp_predict(struct bench_gp_predict_args *a);
void bench_gp_select(struct bench_gp_select_args *a);

#endif /* SWARMFW_KERNEL_BENCH_ENTRY_H */
