/*
 * The listen mission (paper §IV-A and §IV-B, Algorithm 1 lines 7-11): stand still, record the
 * plate's normal acceleration for T seconds through the MPU6050's FIFO, window, FFT and keep
 * the bands around the modal frequencies as one compact record, and share it: every robot
 * records `listen.rounds` records, each starting at a swarm-wide instant (the base station's
 * beacons discipline its clock), broadcasts each band record, and collects everyone else's.
 * It is done when it holds the swarm's records, or `listen.timeout_ms` after its last record.
 */
#ifndef SWARMFW_MISSIONS_LISTEN_H
#define SWARMFW_MISSIONS_LISTEN_H

#include <stdint.h>

#include "missions/sampling.h"
#include "swarmfw/bands.h"
#include "swarmfw/fft.h"
#include "swarmfw/fw.h"
#include "swarmfw/mean.h"
#include "swarmfw/msg.h"
#include "swarmfw/mpu6050.h"
#include "swarmfw/window.h"

/* Rounds of a listen mission at most. */
#define FW_LISTEN_ROUNDS_MAX 8u


struct fw_listen {
	struct bands_record bands;
	uint32_t round;           /* the current round, 0-based (here: no padding before report) */
	struct fw_listen_report report;
	uint64_t start_swarm_us;  /* the current round's start, swarm time (nominal: the broadcast
				   * carries when the record's sample 0 was taken) */
	uint32_t held_count;
	uint8_t held[FW_SWARM_MAX]; /* bit r of held[s]: robot s's record of round r */
	uint8_t processed;        /* 1 once the first band record is ready */
	uint8_t stage;            /* process: the job under way (listen.c) */
	int32_t x_mm;             /* where the base station says the robot stands */
	int32_t y_mm;
	uint8_t located;
	uint8_t share_id;         /* link message id of the record being broadcast */
	uint8_t sharing;          /* 1: share_id is in the outbox, `packed` must stay */
	uint8_t share_pending;    /* 1: `packed` waits for its slot (share_at_local_us) */
	uint16_t locate_seq;
	uint16_t share_bands_len; /* bytes of the packed bands in `packed` */
	uint32_t share_round;     /* the round of the pending record */
	uint64_t share_at_local_us; /* when the pending record goes out (its slot); across phases */
	uint64_t first_sample_local_us[FW_LISTEN_ROUNDS_MAX]; /* each record's sample 0, local */
	uint8_t packed[MSG_BAND_RECORD_MAX_BYTES]; /* the message broadcast, kept for its repair */
	/* What only one phase needs: the phases never overlap, so they share the memory (last:
	 * its 8-byte alignment then costs no padding before it). */
	union {
		struct {
			uint64_t until_us; /* stop asking for the position then */
			uint64_t next_us;
		} sync;
		struct {
			uint64_t wake_us;        /* when the record next wants the FIFO drained */
			uint64_t start_local_us; /* the round's start, local time */
		} record;
		union fw_sampling_job process; /* the job under way: see `stage` (missions/sampling.h) */
		uint64_t share_until_us;   /* share: give up on the previous record's broadcast then */
		uint64_t collect_until_us; /* after the last round: give up waiting then */
	} ph;
};

/* Samples of a record of cfg->imu.record_duration_ms at `rate` (DSP_RECORD_MAX_SAMPLES + 1
 * when too long). */
uint32_t fw_record_samples(const struct fw_config *cfg, const struct mpu6050_rate *rate);

/* The band plan of a record at `rate`: its FFT length and which bins each band keeps. */
int32_t fw_bands_plan_make(const struct fw_config *cfg, const struct mpu6050_rate *rate,
			   struct bands_plan *plan, uint32_t *nfft);

#endif /* SWARMFW_MISSIONS_LISTEN_H */
