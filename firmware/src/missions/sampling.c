/* Taking a sample: record, then mean, window, FFT and bands across steps (see missions/sampling.h). */
#include "missions/sampling.h"

#include <stddef.h>

#include "core/robot.h"
#include "missions/listen.h"
#include "swarmfw/status.h"
#include "swarmfw/trig.h"

enum sampling_stage {
	STAGE_MEAN = 0, /* gravity and bias out, so the FFT's 16 bits go to the vibration */
	STAGE_HANN = 1,
	STAGE_FFT = 2,
	STAGE_BANDS = 3,
	STAGE_DONE = 4,
};

/* The record length and the band plan follow from the rate the IMU really runs at. */
int32_t fw_sampling_record_begin(struct fw_robot *robot, struct fw_listen_report *rep,
				 uint64_t *drain_us, uint64_t now_us)
{
	const struct mpu6050_rate *rate = &robot->dev.imu.rate;
	struct bands_plan plan; /* for the sizes; the bands job makes its own (union fw_sampling_job) */
	void *buf = NULL;

	rep->sample_rate_mhz = rate->rate_mhz;
	rep->samples = fw_record_samples(&robot->cfg, rate);
	int32_t rc = fw_bands_plan_make(&robot->cfg, rate, &plan, &rep->nfft);
	if (rc == FW_OK) {
		rc = bands_record_size(&plan, &rep->record_bytes, &rep->spectrum_bytes,
				       &rep->reduction_ppm);
	}
	if (rc == FW_OK) {
		rc = arena_reset(&robot->arena);
	}
	if (rc == FW_OK) {
		rc = arena_alloc(&robot->arena, rep->nfft * (uint32_t)sizeof(int16_t), 4u, &buf);
	}
	if (rc == FW_OK) {
		rc = mpu6050_record_start(&robot->dev.imu, buf, rep->samples, now_us);
	}
	*drain_us = now_us;
	return rc;
}

int32_t fw_sampling_record_poll(struct fw_robot *robot, uint64_t *drain_us, uint64_t now_us,
				uint32_t irq_bits, uint64_t *wake_us)
{
	const uint8_t line = robot->dev.imu.cfg.irq_line;
	const bool imu_irq = line < HAL_IRQ_COUNT && (irq_bits & (1u << line)) != 0u;

	if (imu_irq) {
		/* The interrupt's own time, not this step's: sample 0's DATA_RDY edge. */
		(void)mpu6050_irq(&robot->dev.imu, fw_irq_last_us(&robot->irq, line));
	}
	if (now_us < *drain_us && !imu_irq) {
		*wake_us = *drain_us < *wake_us ? *drain_us : *wake_us;
		return FW_ERR_BUSY;
	}
	int32_t rc = mpu6050_record_poll(&robot->dev.imu, now_us, drain_us);
	if (rc == FW_ERR_BUSY) {
		*wake_us = *drain_us < *wake_us ? *drain_us : *wake_us;
	}
	return rc;
}

int32_t fw_sampling_process_begin(struct fw_robot *robot, union fw_sampling_job *job,
				  uint8_t *stage, struct fw_listen_report *rep, uint64_t now_us)
{
	const struct mpu6050_record *rec = &robot->dev.imu.rec;

	rep->record_end_us = now_us;
	rep->restarts = rec->restarts;
	rep->record_start_us = rec->start_us;
	*stage = STAGE_MEAN;
	return dsp_mean_job_begin(&job->mean, rec->buf, rep->samples);
}

/* The job of the current stage has ended: take its result and begin the next one. */
static int32_t stage_next(struct fw_robot *robot, union fw_sampling_job *job, uint8_t *stage,
			  struct fw_listen_report *rep, struct bands_record *bands,
			  int32_t *spectrum_exp)
{
	int16_t *x = robot->dev.imu.rec.buf;
	int32_t exp = 0;
	int32_t rc;

	switch (*stage) {
	case STAGE_MEAN: {
		struct dsp_hann_q15 window;
		rc = dsp_mean_job_finish(&job->mean, &rep->mean_raw);
		if (rc == FW_OK) {
			rc = dsp_hann_init_q15(&window, rep->samples);
		}
		if (rc == FW_OK) {
			rc = dsp_hann_job_begin(&job->hann, &window, x, rep->nfft, 0);
		}
		break;
	}
	case STAGE_HANN: {
		struct dsp_rfft_q15 fft;
		rc = dsp_hann_job_finish(&job->hann, &exp);
		if (rc == FW_OK) {
			rc = dsp_rfft_init_q15(&fft, rep->nfft);
		}
		if (rc == FW_OK) {
			rc = dsp_rfft_job_begin(&job->fft, &fft, x, exp);
		}
		break;
	}
	case STAGE_FFT: {
		uint32_t nfft = 0u;
		rc = dsp_rfft_job_finish(&job->fft, &exp);
		if (rc == FW_OK) {
			rc = fw_bands_plan_make(&robot->cfg, &robot->dev.imu.rate, &job->bands.plan, &nfft);
		}
		if (rc == FW_OK && nfft != rep->nfft) {
			rc = FW_ERR_STATE; /* the IMU's rate changed under the record */
		}
		if (rc == FW_OK && bands != NULL) {
			rc = bands_select_job_begin(&job->bands.job, &job->bands.plan, x, exp, bands);
		} else if (rc == FW_OK) {
			*spectrum_exp = exp;
			*stage = STAGE_BANDS; /* no band record: done after this */
		}
		break;
	}
	default: /* STAGE_BANDS */
		rc = FW_OK;
		break;
	}
	(*stage)++;
	return rc;
}

static int32_t stage_step(union fw_sampling_job *job, uint8_t stage, struct work_budget *work)
{
	switch (stage) {
	case STAGE_MEAN:
		return dsp_mean_job_step(&job->mean, work);
	case STAGE_HANN:
		return dsp_hann_job_step(&job->hann, work);
	case STAGE_FFT:
		return dsp_rfft_job_step(&job->fft, work);
	case STAGE_BANDS:
		return bands_select_job_step(&job->bands.job, work);
	default:
		return FW_ERR_STATE;
	}
}

int32_t fw_sampling_process_step(struct fw_robot *robot, union fw_sampling_job *job,
				 uint8_t *stage, struct fw_listen_report *rep,
				 struct bands_record *bands, int32_t *spectrum_exp,
				 struct work_budget *work)
{
	int32_t rc = FW_OK;

	if (bands == NULL && spectrum_exp == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	while (rc == FW_OK && *stage != STAGE_DONE) {
		rc = stage_step(job, *stage, work);
		if (rc == FW_OK) {
			rc = stage_next(robot, job, stage, rep, bands, spectrum_exp);
		}
	}
	return rc;
}

int32_t fw_sampling_band_peaks(const int16_t *spectrum, int32_t exp, const struct bands_plan *plan,
			       int16_t *mant, uint32_t cap, int8_t *peak_exp, struct work_budget *work)
{
	uint32_t peak[BANDS_MAX];
	uint32_t top = 0u;

	if (spectrum == NULL || plan == NULL || mant == NULL || peak_exp == NULL ||
	    plan->count > cap || plan->count > BANDS_MAX) {
		return FW_ERR_INVALID_ARG;
	}
	const uint32_t half = plan->nfft / 2u;
	for (uint32_t b = 0; b < plan->count; b++) {
		uint32_t best = 0u;
		int32_t best_re = 0;
		int32_t best_im = 0;
		for (uint32_t k = plan->first_bin[b]; k < plan->first_bin[b] + plan->bin_count[b]; k++) {
			int32_t re;
			int32_t im = 0;
			if (k == 0u || k == half) {
				re = spectrum[k == 0u ? 0u : 1u]; /* the two real bins share buf[0..1] */
			} else {
				re = spectrum[2u * k];
				im = spectrum[2u * k + 1u];
			}
			const uint32_t p = (uint32_t)(re * re) + (uint32_t)(im * im);
			if (p > best) {
				best = p;
				best_re = re;
				best_im = im;
			}
		}
		peak[b] = trig_hypot_u32(best_re, best_im); /* <= 46341 */
		top = peak[b] > top ? peak[b] : top;
	}
	/* one bit less when the largest needs 16 */
	const int32_t shift = top > (uint32_t)INT16_MAX ? 1 : 0;
	for (uint32_t b = 0; b < plan->count; b++) {
		mant[b] = (int16_t)((peak[b] + (uint32_t)shift) >> shift);
	}
	const int32_t e = exp + shift;
	*peak_exp = (int8_t)(e > INT8_MAX ? INT8_MAX : (e < INT8_MIN ? INT8_MIN : e));
	if (work != NULL) {
		work_charge(work, plan->total_bins * SAMPLING_PEAK_CYCLES_PER_BIN);
	}
	return FW_OK;
}
