/*
 * Entry points of kernels.elf (see bench_entry.h). Each one is the code a robot runs for that
 * step, plan initialisation included, so the measured cost is the cost on the robot.
 */
#include "bench_entry.h"

#include <stddef.h>
#include <string.h>

#include "swarmfw/status.h"
#include "swarmfw/work.h"

void bench_job_sizes(struct bench_job_sizes *a)
{
	a->hann_job = sizeof(struct dsp_hann_job);
	a->rfft_job = sizeof(struct dsp_rfft_job);
	a->bands_job = sizeof(struct bands_select_job);
	a->gp_fit_job = sizeof(struct gp_fit_job);
	a->gp_predict_job = sizeof(struct gp_predict_job);
	a->gp_select_job = sizeof(struct gp_select_job);
	a->gp_model = sizeof(struct gp_model);
	a->arena = sizeof(struct arena);
	a->bands_plan = sizeof(struct bands_plan);
	a->mean_job = sizeof(struct dsp_mean_job);
	a->irq_pending = sizeof(struct fw_irq_pending);
	a->irq_pending_bits = offsetof(struct fw_irq_pending, bits);
	a->devices = sizeof(struct fw_devices);
	a->devices_failed = offsetof(struct fw_devices, failed);
	a->devices_fault = offsetof(struct fw_devices, fault);
}

/* A step entry per job: a fresh budget of limit_cycles, one step, what it charged. */
#define BENCH_STEP(name, job_type, step_fn)                        \
	void name(struct bench_step_args *a)                      \
	{                                                          \
		struct work_budget w;                              \
		work_budget_init(&w, a->limit_cycles);             \
		a->status = step_fn((struct job_type *)a->job, &w); \
		a->used_cycles = w.used_cycles;                    \
	}

BENCH_STEP(bench_mean_step, dsp_mean_job, dsp_mean_job_step)
BENCH_STEP(bench_window_step, dsp_hann_job, dsp_hann_job_step)
BENCH_STEP(bench_rfft_step, dsp_rfft_job, dsp_rfft_job_step)
BENCH_STEP(bench_bands_step, bands_select_job, bands_select_job_step)
BENCH_STEP(bench_gp_fit_step, gp_fit_job, gp_fit_job_step)
BENCH_STEP(bench_gp_predict_step, gp_predict_job, gp_predict_job_step)
BENCH_STEP(bench_gp_select_step, gp_select_job, gp_select_job_step)
BENCH_STEP(bench_modal_step, modal_job, modal_job_step)
BENCH_STEP(bench_tgp_step, tgp_job, tgp_job_step)
BENCH_STEP(bench_prior_check_step, prior_table_check_job, prior_table_check_job_step)
BENCH_STEP(bench_damage_step, damage_job, damage_job_step)

/* ---- the on-board estimation ----------------------------------------------------------------- */

/* Storage read as on the robot: the SAMD21's NVM is memory-mapped flash, read by a copy. */
static int32_t bench_nvm_read(void *ctx, uint32_t offset, uint8_t *data, uint32_t len)
{
	memcpy(data, (const uint8_t *)ctx + offset, len);
	return FW_OK;
}

static const struct hal_ops bench_hal_ops = {.nvm_read = bench_nvm_read};

void bench_estimation_sizes(struct bench_estimation_sizes *a)
{
	a->modal_job = sizeof(struct modal_job);
	a->tgp_job = sizeof(struct tgp_job);
	a->damage_job = sizeof(struct damage_job);
	a->prior_table = sizeof(struct prior_table);
	a->prior_check_job = sizeof(struct prior_table_check_job);
	a->mode_samples = sizeof(struct mode_samples);
	a->hal = sizeof(struct hal);
	a->damage_config = sizeof(struct damage_config);
}

void bench_modal_begin(struct bench_modal_begin_args *a)
{
	struct modal_bins roving;
	struct modal_bins reference;
	int32_t st = modal_bins_of_record(a->rec, &roving);
	if (st == FW_OK) {
		st = modal_bins_of_packed(a->packed, a->packed_len, &reference);
	}
	if (st == FW_OK) {
		st = modal_job_begin((struct modal_job *)a->job, &roving, &reference, a->rate_mhz, a->dt_us);
	}
	a->status = st;
}

void bench_modal_finish(struct bench_modal_finish_args *a)
{
	struct modal_values v;
	a->status = modal_job_finish((const struct modal_job *)a->job, &v);
	if (a->status == FW_OK) {
		for (uint32_t i = 0; i < v.count; i++) {
			a->values[i] = v.value[i];
		}
	}
}

void bench_tgp_begin(struct bench_tgp_begin_args *a)
{
	int32_t st = arena_init(a->arena, a->arena_mem, a->arena_bytes);
	if (st == FW_OK) {
		st = tgp_job_begin((struct tgp_job *)a->job, a->arena, a->kernel, a->samples, a->stride,
				   a->value_index, a->value_exp, a->index, a->n, a->origin_x_um,
				   a->origin_y_um, a->grid_x_um, a->na, a->grid_y_um, a->nb);
	}
	a->status = st;
}

void bench_tgp_finish(struct bench_tgp_finish_args *a)
{
	a->status = tgp_job_finish((const struct tgp_job *)a->job, &a->mean, &a->mean_exp);
}

void bench_prior_open(struct bench_prior_open_args *a)
{
	a->hal->ops = &bench_hal_ops;
	a->hal->ctx = (void *)(uintptr_t)a->image;
	a->status = prior_table_open(a->table, a->image, PRIOR_TABLE_HEADER_BYTES);
}

void bench_prior_check_begin(struct bench_prior_check_begin_args *a)
{
	a->status = prior_table_check_job_begin((struct prior_table_check_job *)a->job, a->table, a->hal);
}

void bench_store_fill(struct bench_store_fill_args *a)
{
	int32_t st = mode_samples_init(a->store, 2u);
	for (uint32_t i = 0; st == FW_OK && i < a->n; i++) {
		const int16_t *w = &a->words[4u * i];
		st = mode_samples_add(a->store, w[0], w[1], (int8_t)a->exps[i], &w[2], NULL);
	}
	a->status = st;
}

void bench_damage_begin(struct bench_damage_begin_args *a)
{
	int32_t st = arena_init(a->arena, a->arena_mem, a->arena_bytes);
	if (st == FW_OK) {
		st = damage_job_begin((struct damage_job *)a->job, a->cfg, a->store, a->table, a->hal,
				      a->arena, a->flags, a->flags_bytes, a->d_tile, a->train);
	}
	a->status = st;
}

void bench_damage_finish(struct bench_damage_finish_args *a)
{
	a->status = damage_job_finish((const struct damage_job *)a->job, a->stats);
}

void bench_mean_begin(struct bench_mean_begin_args *a)
{
	a->status = dsp_mean_job_begin((struct dsp_mean_job *)a->job, a->buf, a->n);
}

void bench_mean_finish(struct bench_mean_finish_args *a)
{
	a->status = dsp_mean_job_finish((const struct dsp_mean_job *)a->job, &a->mean);
}

void bench_window_begin(struct bench_window_begin_args *a)
{
	struct dsp_hann_q15 w;
	int32_t st = dsp_hann_init_q15(&w, a->n_samples);
	if (st == FW_OK) {
		st = dsp_hann_job_begin((struct dsp_hann_job *)a->job, &w, a->buf, a->nfft, a->block_exp);
	}
	a->status = st;
}

void bench_window_finish(struct bench_exp_finish_args *a)
{
	a->status = dsp_hann_job_finish((const struct dsp_hann_job *)a->job, &a->block_exp);
}

void bench_rfft_begin(struct bench_rfft_begin_args *a)
{
	struct dsp_rfft_q15 f;
	int32_t st = dsp_rfft_init_q15(&f, a->nfft);
	if (st == FW_OK) {
		st = dsp_rfft_job_begin((struct dsp_rfft_job *)a->job, &f, a->buf, a->block_exp);
	}
	a->status = st;
}

void bench_rfft_finish(struct bench_exp_finish_args *a)
{
	a->status = dsp_rfft_job_finish((const struct dsp_rfft_job *)a->job, &a->block_exp);
}

void bench_bands_plan(struct bench_bands_plan_args *a)
{
	a->status = bands_plan_init(a->plan, a->cfg, a->nfft);
}

void bench_bands_begin(struct bench_bands_begin_args *a)
{
	a->status = bands_select_job_begin((struct bands_select_job *)a->job, a->plan, a->buf,
					   a->block_exp, a->rec);
}

void bench_gp_fit_begin(struct bench_gp_fit_begin_args *a)
{
	int32_t st = arena_init(a->arena, a->arena_mem, a->arena_bytes);
	if (st == FW_OK) {
		st = gp_fit_job_begin((struct gp_fit_job *)a->job, a->model, a->arena, a->kernel, a->xy,
				      a->values, a->n, a->origin_x, a->origin_y);
	}
	a->status = st;
}

void bench_gp_fit_finish(struct bench_status_args *a)
{
	a->status = gp_fit_job_finish((const struct gp_fit_job *)a->job);
}

void bench_gp_predict_begin(struct bench_gp_predict_begin_args *a)
{
	a->status = gp_predict_job_begin((struct gp_predict_job *)a->job, a->model, a->queries,
					 a->count, a->mean, a->var);
}

void bench_gp_predict_finish(struct bench_status_args *a)
{
	a->status = gp_predict_job_finish((const struct gp_predict_job *)a->job);
}

void bench_gp_select_begin(struct bench_gp_select_begin_args *a)
{
	int32_t st = arena_init(a->arena, a->arena_mem, a->arena_bytes);
	if (st == FW_OK) {
		st = gp_select_job_begin((struct gp_select_job *)a->job, a->cfg, a->arena, a->xk, a->yk,
					 a->samples, a->n_samples);
	}
	a->status = st;
}

void bench_gp_select_finish(struct bench_gp_select_finish_args *a)
{
	a->status = gp_select_job_finish((const struct gp_select_job *)a->job, a->out);
	a->arena_high_water = a->arena->high_water;
}

void bench_irq_set(struct bench_irq_args *a)
{
	fw_irq_pending_set(a->pending, (uint8_t)a->line,
			   ((uint64_t)a->now_us_hi << 32) | (uint64_t)a->now_us_lo);
}

void bench_irq_take(struct bench_irq_args *a)
{
	a->bits = fw_irq_pending_take(a->pending);
}

void bench_device_fail(struct bench_device_fail_args *a)
{
	fw_devices_fail(a->devices, a->device, a->status);
}

void bench_mean(struct bench_mean_args *a)
{
	a->status = dsp_mean_remove_q15(a->buf, a->n, &a->mean);
}

void bench_window_init(struct bench_init_args *a)
{
	a->status = dsp_hann_init_q15((struct dsp_hann_q15 *)a->plan, a->n);
}

void bench_rfft_init(struct bench_init_args *a)
{
	a->status = dsp_rfft_init_q15((struct dsp_rfft_q15 *)a->plan, a->n);
}

void bench_window(struct bench_window_args *a)
{
	struct dsp_hann_q15 w;
	int32_t st = dsp_hann_init_q15(&w, a->n_samples);
	if (st == FW_OK) {
		st = dsp_hann_apply_q15(&w, a->buf, a->nfft, &a->block_exp);
	}
	a->status = st;
}

void bench_rfft(struct bench_rfft_args *a)
{
	struct dsp_rfft_q15 f;
	int32_t st = dsp_rfft_init_q15(&f, a->nfft);
	if (st == FW_OK) {
		st = dsp_rfft_q15(&f, a->buf, &a->block_exp);
	}
	a->status = st;
}

void bench_bands(struct bench_bands_args *a)
{
	struct bands_plan plan;
	int32_t st = bands_plan_init(&plan, a->cfg, a->nfft);
	if (st == FW_OK) {
		st = bands_select_q15(&plan, a->buf, a->block_exp, a->rec);
	}
	a->status = st;
}

void bench_gp_predict(struct bench_gp_predict_args *a)
{
	struct arena ar;
	struct gp_model m;
	int32_t st = arena_init(&ar, a->arena_mem, a->arena_bytes);
	if (st == FW_OK) {
		st = gp_fit_f32(&m, &ar, a->kernel, a->xy, a->values, a->n, a->origin_x, a->origin_y);
	}
	if (st == FW_OK) {
		st = gp_predict_f32(&m, a->queries, a->count, a->mean, a->var);
	}
	a->status = st;
}

void bench_gp_select(struct bench_gp_select_args *a)
{
	struct arena ar;
	int32_t st = arena_init(&ar, a->arena_mem, a->arena_bytes);
	if (st == FW_OK) {
		st = gp_select_target_f32(a->cfg, &ar, a->xk, a->yk, a->samples, a->n_samples, a->out);
	}
	a->arena_high_water = ar.high_water;
	a->status = st;
}
