/*
 * The inspect mission (paper Algorithm 1 whole, §IV-C to §IV-E): the explore mission's loop,
 * each sample reduced to one value per mode on board, then the damage map on board.
 *
 * Two roles, by robot id:
 *   - robot INSPECT_REFERENCE_ID (0), the reference, stands where the host put it (the midpoint
 *     of a free edge, (0.5, 0.02) on the paper's plate: an antinode of both dominant modes)
 *     and broadcasts band records (MSG_TYPE_BAND_RECORD): under the `reference` estimator one
 *     of every slot (records start at swarm time first_ms + k slot_ms, k = record_seq); under
 *     `fdd` its first record, again every share_ms. It holds no samples and makes no map.
 *   - every other robot explores (missions/explore.h). After each record it waits, the FFT of
 *     its record in the arena, for the reference's band record (`reference`: the one of the
 *     same slot; `fdd`: the one record), and takes its mode values with modal_job
 *     (swarmfw/modal.h: Re sum A R^* / sum |R|^2 per band, the records' timing difference
 *     corrected). The sample's broadcast (MSG_TYPE_SAMPLE) carries them: every robot holds the
 *     swarm's samples (struct mode_samples, 8 bytes a sample for two modes). A sample whose
 *     reference never came is shared with INSPECT_NO_VALUE as its mantissas: its position
 *     counts for the exploration, not for the estimation.
 *   Once the exploration is over (no target left) and swarm time has reached explore_ms, the
 *   robot computes its damage map (swarmfw/damage_map.h: tiled GP of phi - phi_prior,
 *   curvature, D, z-score in two passes, flags z > theta_z), with the intact plate's
 *   calibration table from its storage (swarmfw/prior_table.h), and sends the bitmap to the
 *   base station (MSG_TYPE_DETECTION_MAP). Then it is done.
 *
 * Timing: under `reference` a rover's records start at the reference's slot instants; under
 * `fdd` on a grid of INSPECT_FDD_GRID_US (the frozen excitation maps a record's times to its
 * own start, so only the first sample's phase within the grid matters). The timing difference
 * is dt = (t_A - t_R) wrapped into the grid, t the swarm times of the records' first samples.
 *
 * Memory: the state lives in the mission union. A rover: the explore state (first, so the
 * explore mission's phases find it where they look), the samples and a few words; the job of
 * its mode values, the reference record's copy, and later the whole estimation (the table's
 * header, the damage job, its flags, scratch and the tile GP) are in the arena, which no record
 * occupies then. The reference: a band record and its packed message.
 */
#ifndef SWARMFW_MISSIONS_INSPECT_H
#define SWARMFW_MISSIONS_INSPECT_H

#include <stdint.h>

#include "missions/explore.h"
#include "missions/sampling.h"
#include "swarmfw/bands.h"
#include "swarmfw/damage_map.h"
#include "swarmfw/fw.h"
#include "swarmfw/mode_samples.h"
#include "swarmfw/msg.h"

#define INSPECT_REFERENCE_ID 0u
/* fdd: records start on this swarm-time grid. */
#define INSPECT_FDD_GRID_US 10000u
/* A sample without values: every mantissa of its message is this. */
#define INSPECT_NO_VALUE INT16_MIN

/* The rover's own state beside the explore state. */
struct fw_inspect_rover {
	struct fw_explore explore; /* first: the explore phases' state(robot) */
	struct mode_samples samples;
	struct modal_job *modal;   /* the mode values' job (arena) */
	struct damage_job *damage; /* the estimation's job (arena) */
	uint8_t *flags;            /* the map (arena) */
	uint8_t *packed;           /* the map's message (arena) */
	int16_t *ref_copy;         /* the reference record's copy (arena) */
	void *est;                 /* the calibration table and its check (arena) */
	float *d_out;              /* host tests only: D of every cell (damage_job_d_out) */
	uint32_t d_out_count;
	uint64_t first_swarm_us;   /* the own record's first sample, swarm time */
	uint64_t give_up_us;       /* values: no reference record after this (local) */
	uint32_t slot;             /* reference: the slot of the own record */
	uint32_t bins_bytes;       /* the own bins, compacted at the arena's start */
	uint16_t map_bytes;
	uint8_t values_stage;      /* 0: waiting for the reference, 1: the job runs */
	uint8_t est_stage;
	uint8_t ref_ready;         /* the reference's copy is in the arena */
	uint8_t map_id;
	uint8_t map_sending;
	uint8_t map_tries;
	uint8_t estimating;        /* the store serves the estimation: no more samples in it */
	int32_t est_status;
	struct damage_stats stats;
	struct fw_inspect_report rep;
};

struct fw_inspect_reference {
	struct bands_record bands;
	union fw_sampling_job proc;
	struct fw_listen_report record;
	uint64_t drain_us;
	uint64_t start_swarm_us;   /* the current record's nominal start */
	uint64_t first_swarm_us;   /* its first sample, swarm time */
	uint64_t next_share_us;    /* fdd: the next re-broadcast (local) */
	uint64_t sync_until_us;
	uint32_t slot;             /* the current record's slot */
	uint32_t records;
	uint32_t broadcasts;
	uint8_t stage;
	uint8_t share_id;
	uint8_t sharing;
	uint8_t have_record;       /* `packed` holds a record */
	uint16_t packed_len;
	uint8_t packed[MSG_BAND_RECORD_MAX_BYTES];
};

struct fw_inspect {
	union {
		struct fw_inspect_rover rover;
		struct fw_inspect_reference ref;
	} u;
};

/* The damage map's configuration of a robot's configuration (the GP's l = length_factor l,
 * sigma_n / sigma_v at least noise_floor). */
void fw_inspect_damage_config(const struct fw_config *cfg, struct damage_config *out);

/* Bytes of the arena the estimation needs at most, for a grid of `cells` cells. */
uint32_t fw_inspect_arena_bytes(const struct fw_config *cfg, uint32_t cells);

#endif /* SWARMFW_MISSIONS_INSPECT_H */
