/*
 * Taking a sample, for every mission that records (listen, explore; paper Algorithm 1 lines
 * 7-11): a record of T s of the plate's normal acceleration through the MPU6050's FIFO into
 * the arena, then its processing on board as resumable jobs, one stage after the other across
 * steps: the record's mean removed (gravity and bias out, so the FFT's 16 bits go to the
 * vibration), the Hann window, the real FFT in place, and the bands around the modal
 * frequencies kept as one compact record (a mission that needs no band record stops after the
 * FFT, with the band plan made, and reads what it needs from the spectrum: e.g. the band
 * peaks).
 *
 * The robot must stand still and its IMU be READY (no gyro stream) when a record begins. The
 * record occupies the arena until the processing is over; then the arena is free again. The
 * state lives in the mission's: its report, the drain time, the job and its stage.
 */
#ifndef SWARMFW_MISSIONS_SAMPLING_H
#define SWARMFW_MISSIONS_SAMPLING_H

#include <stdint.h>

#include "swarmfw/bands.h"
#include "swarmfw/fft.h"
#include "swarmfw/fw.h"
#include "swarmfw/mean.h"
#include "swarmfw/window.h"
#include "swarmfw/work.h"

struct fw_robot;

/* Cycles charged per bin by fw_sampling_band_peaks (two multiplies, an add, a compare): an
 * estimate of the loop, not measured on the target. */
#define SAMPLING_PEAK_CYCLES_PER_BIN 20u

/*
 * The job under way (one at a time, so they share their memory); the band plan stays beside
 * the bands job, which reads it until it is done.
 */
union fw_sampling_job {
	struct dsp_mean_job mean;
	struct dsp_hann_job hann;
	struct dsp_rfft_job fft;
	struct {
		struct bands_plan plan;
		struct bands_select_job job;
	} bands;
};

/*
 * Starts a record now: its length and size figures from the IMU's real rate into `rep`, the
 * record buffer from the arena (reset), the FIFO on; *drain_us is when to drain it first.
 * FW_OK or the failure.
 */
int32_t fw_sampling_record_begin(struct fw_robot *robot, struct fw_listen_report *rep,
				 uint64_t *drain_us, uint64_t now_us);

/*
 * Drains the FIFO when due (*drain_us) or on the IMU's interrupt (`irq_bits`), whose time
 * (the ISR's, not this step's) goes to the driver to stamp sample 0 (swarmfw/mpu6050.h: rec.
 * first_sample_us and rec.stamp once the record is complete). FW_ERR_BUSY
 * with *wake_us lowered while recording, FW_OK when the record is complete (in RAM once this
 * step's FIFO reads are over), else the driver's failure.
 */
int32_t fw_sampling_record_poll(struct fw_robot *robot, uint64_t *drain_us, uint64_t now_us,
				uint32_t irq_bits, uint64_t *wake_us);

/*
 * The record is complete: the step that read its last samples is over. Fills the record's
 * figures of `rep` (record_end_us = now_us, restarts, record_start_us) and begins the first
 * job. FW_OK or the failure.
 */
int32_t fw_sampling_process_begin(struct fw_robot *robot, union fw_sampling_job *job,
				  uint8_t *stage, struct fw_listen_report *rep, uint64_t now_us);

/*
 * Runs the jobs within `work`; a job that ends hands its result to the next one, which begins
 * in the same step (the plans are made then, uncharged). FW_ERR_BUSY while jobs remain (call
 * again at once), FW_OK when done, else a kernel's failure. With `bands` not NULL the band
 * record is made there (the record's mean into rep->mean_raw); with NULL the processing stops
 * after the FFT, job->bands.plan is the band plan and *spectrum_exp the spectrum's exponent
 * (the spectrum is the record's buffer, swarmfw/fft.h's layout).
 */
int32_t fw_sampling_process_step(struct fw_robot *robot, union fw_sampling_job *job,
				 uint8_t *stage, struct fw_listen_report *rep,
				 struct bands_record *bands, int32_t *spectrum_exp,
				 struct work_budget *work);

/*
 * The largest bin magnitude |A_i| of each band of `plan` in the packed spectrum (exponent
 * `exp`): a crude operating deflection shape, mant[i] * 2^*peak_exp in the units of the
 * record's raw samples, |mant| <= 32767, one exponent for all. Charges
 * SAMPLING_PEAK_CYCLES_PER_BIN per bin to `work` (may be NULL). FW_OK, or FW_ERR_INVALID_ARG
 * for NULL pointers or more than `cap` bands.
 */
int32_t fw_sampling_band_peaks(const int16_t *spectrum, int32_t exp, const struct bands_plan *plan,
			       int16_t *mant, uint32_t cap, int8_t *peak_exp, struct work_budget *work);

#endif /* SWARMFW_MISSIONS_SAMPLING_H */
