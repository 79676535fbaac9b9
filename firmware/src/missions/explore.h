/*
 * The explore mission (paper §IV-C, §IV-D, Algorithm 1; Stage I of §V): boot, synchronise the
 * clock on the base station's beacons and learn the position from it, then Algorithm 1's
 * loop: stand still and settle (the accelerometer must hear the plate, not the robot), record
 * T s and process it (window, FFT, bands), broadcast the sample (its position and, until the
 * estimation defines the mode values, the largest bin magnitude of each band), choose the
 * next target by GP variance over every sample position known (its own and the ones heard:
 * gp_select_job, candidates restricted to the plate less edge_margin_mm), and navigate there:
 * turn with the gyro, drive with the encoders, a position request to the base station after
 * each leg, odometry in between. An obstacle within avoid_range_mm seen by a ToF sensor (not
 * the rim where the robot expects it) makes it turn by U(-pi, pi) and drive
 * U(avoid_drive_min_mm, avoid_drive_max_mm), then resume; avoid_max avoidances in one
 * navigation step, or a sample heard within theta_x of its target, make it replan from where
 * it stands. A wheel that stalls, or a leg that does not move the robot, is a stuck event:
 * logged, counted, the robot backs off and replans; stuck_max of them in a row stop it in its
 * fault state (FW_ERR_TIMEOUT). When no target remains the mission is done.
 *
 * Memory: the state lives in the robot's mission union (beside listen's); the GP selection's
 * job, its sample list and its matrices are in the arena, which the record leaves free.
 */
#ifndef SWARMFW_MISSIONS_EXPLORE_H
#define SWARMFW_MISSIONS_EXPLORE_H

#include <stdint.h>

#include "missions/sampling.h"
#include "swarmfw/fw.h"
#include "swarmfw/gp.h"
#include "swarmfw/motion.h"
#include "swarmfw/sample_store.h"

/* The three VL53L0X of the front PCB (host.sim.devices.scene.DEFAULT_MOUNTS; a test checks
 * that both agree): 30 mm ahead of the axle, the outer ones 10 mm to each side looking 30
 * degrees out; each cone is 25 degrees wide. */
#define EXPLORE_TOF_AHEAD_UM 30000
#define EXPLORE_TOF_SIDE_UM 10000
#define EXPLORE_TOF_ANGLE_MDEG 30000
#define EXPLORE_TOF_HALF_FOV_MDEG 12500

struct fw_explore {
	struct motion motion;
	union fw_sampling_job proc;    /* the record's processing (missions/sampling.h) */
	struct fw_listen_report record; /* the last record's figures */
	uint64_t drain_us;          /* when the record next wants the FIFO drained */
	int32_t spectrum_exp;       /* the processed record's spectrum exponent */
	int16_t peak_mant[BANDS_MAX]; /* its band peaks |A_i| = peak_mant[i] * 2^peak_exp */
	int8_t peak_exp;
	uint8_t stage;              /* the processing's stage */
	uint8_t peaks_done;         /* the band peaks are known */
	struct sample_store store;
	struct fw_explore_report rep;
	struct gp_select_job *job;  /* the selection under way (in the arena) */
	float *near_xy_m;           /* its sample list (in the arena) */
	uint32_t near_bound;        /* ... the squared distance (mm^2) that bounds the list */
	uint64_t fix_next_us;       /* position requests: the next one */
	uint64_t fix_until_us;      /* ... and when to give up waiting */
	uint64_t sync_until_us;     /* the clock: stop waiting for beacons then */
	uint64_t record_swarm_us;   /* the record's start, swarm time (what the sample says) */
	uint64_t share_at_us;       /* the sample goes out then (random access) */
	uint32_t rng;               /* xorshift32, seeded from the entropy source */
	int32_t target_x_mm;        /* the current target */
	int32_t target_y_mm;
	int32_t leg_x_um;           /* the fix a leg started from */
	int32_t leg_y_um;
	uint32_t leg_drive_um;      /* the leg's commanded drive (its progress check) */
	uint32_t avoid_count;       /* avoidances in this navigation step */
	uint32_t target_legs;       /* legs toward the current target */
	uint32_t stuck_run;         /* stuck events in a row */
	uint16_t fix_seq;           /* sequence of the position request awaited */
	uint16_t sample_seq;        /* own samples so far (the message's sample_index) */
	uint8_t located;            /* a fix was ever taken */
	uint8_t fix_pending;        /* a position request awaits its reply */
	uint8_t target_valid;
	uint8_t target_taken;       /* a sample was heard within theta_x of the target */
	uint8_t replan;             /* the next fix leads to a new selection */
	uint8_t leg_active;         /* a leg's drive ran since the last fix */
	uint8_t leg_avoided;        /* ... and it avoided something */
	uint8_t warned;             /* the "no position yet" warning is out */
	uint8_t select_stage;       /* 0: the list is to be made, 1: the job runs */
	uint8_t reserved[3];
};

#endif /* SWARMFW_MISSIONS_EXPLORE_H */
