/*
 * The firmware's public API: one robot, driven by its host.
 *
 * All state of one robot lives in one `struct fw_robot` that the caller owns (a static instance
 * on the target, `fw_instance_size()` bytes per robot on the host). The robot owns its devices
 * (IMU, the three ToF sensors, the radio), one scratch arena and its messages. Nothing is
 * global, so any number of robots run side by side in one process.
 *
 * The firmware never blocks. `fw_step()` does the work that is due at `now_us` and says when it
 * wants to run next; interrupts are delivered with `fw_irq()`, which does at once only what
 * cannot wait (the radio's RX FIFO is drained into RAM) and leaves the rest to the next step.
 * Time comes only from the caller: `now_us` is the robot's own clock.
 *
 * CPU time. Both calls report in `struct fw_run` the cycles their work costs on the SAMD21 at
 * 48 MHz, from the kernels' cost models (swarmfw/cost_model.h). A step does at most
 * WORK_STEP_KERNEL_CYCLES of kernel work; long kernels resume in the following steps. The host
 * keeps the robot busy for that time; on the target the figure is informational.
 *
 * A mission is a const table of phases (firmware/src/missions/), chosen by name
 * (fw_mission_name()). Each phase names the devices it cannot do without: a device failing in a
 * phase that needs it stops the robot (FW_STATE_FAULT); any other device failure leaves the
 * robot running, degraded, and reported (fw_report.degraded).
 */
#ifndef SWARMFW_FW_H
#define SWARMFW_FW_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "swarmfw/bands.h"
#include "swarmfw/hal.h"
#include "swarmfw/link.h"
#include "swarmfw/timesync.h"

#define FW_API_VERSION 3

/* The largest swarm: robot ids are below it, and the node ids 254 and 255 (base station,
 * broadcast) stay free. */
#define FW_SWARM_MAX 254u

/* Rounds of a listen mission at most (fw_config.listen.rounds). */
#define FW_LISTEN_ROUNDS_MAX 8u

/* Sentinel for "no wake-up wanted": the robot waits for an interrupt. */
#define FW_WAKE_NEVER HAL_WAKE_NEVER

/* Missions, by number; the host names them with fw_mission_name(). */
enum fw_mission_id {
	FW_MISSION_HEARTBEAT = 0, /* only the heartbeat; the devices are booted and watched */
	FW_MISSION_LISTEN = 1,    /* stand still, record the plate, compute the band record, done */
	FW_MISSION_EXPLORE = 2,   /* Algorithm 1's exploration: sample, share, choose, drive, repeat */
	FW_MISSION_INSPECT = 3,   /* explore, take each sample's mode values, the damage map on board */
	FW_MISSION_COUNT = 4,
};

/* The inspect mission's mode-value estimators (fw_inspect_config.estimator). */
enum fw_estimator {
	FW_ESTIMATOR_REFERENCE = 0, /* transmissibility against the reference's record of the slot */
	FW_ESTIMATOR_FDD = 1,       /* projection on the reference's one record (frozen excitation) */
	FW_ESTIMATOR_COUNT = 2,
};

/* The robot's devices, as bits of fw_report.degraded and of a phase's needs. */
enum fw_device {
	FW_DEVICE_IMU = 0,   /* MPU6050 */
	FW_DEVICE_TOF = 1,   /* the three VL53L0X (degraded as soon as one of them fails) */
	FW_DEVICE_RADIO = 2, /* nRF24L01 */
	FW_DEVICE_COUNT = 3,
};

/* LED heartbeat: shows the robot is alive. */
struct fw_heartbeat_config {
	uint32_t period_us; /* LED toggle period, 1000..60000000 */
	uint32_t log;       /* 1: log every heartbeat, 0: only count it */
	uint32_t limit;     /* heartbeat mission: done after this many; 0: never done */
};

/* MPU6050 and the records taken with it. */
struct fw_imu_config {
	uint32_t sample_rate_hz;     /* requested; the MPU6050 runs at the nearest rate it can */
	uint32_t dlpf_cfg;           /* DLPF_CFG 0..6 (0: filter off, 8 kHz gyro clock) */
	uint32_t accel_range;        /* 0..3: +-2, 4, 8, 16 g */
	uint32_t record_duration_ms; /* length T of a record, at the real sample rate */
};

/* The bands kept of each record's spectrum (paper §IV-B, eq. 1). */
struct fw_bands_config {
	uint32_t count;                     /* M, 1..BANDS_MAX */
	uint32_t centre_mhz[BANDS_MAX];     /* f_i, millihertz */
	uint32_t width_mhz[BANDS_MAX];      /* delta_f_i, millihertz */
};

/* The nRF24L01 and the link layer over it (swarmfw/link.h). */
struct fw_radio_config {
	uint32_t channel;        /* RF channel 0..125 (2400 + channel MHz) */
	uint32_t data_rate;      /* enum nrf24l01_data_rate: 0 250 kbps, 1 1 Mbps, 2 2 Mbps */
	uint32_t retries;        /* auto-retransmits of an acked packet, 0..15 */
	uint32_t retry_delay_us; /* ARD, 250..4000 in steps of 250 */
	uint32_t repair;         /* broadcast repair, enum link_repair: 0 none, 1 repeat, 2 NACK */
	uint32_t repeat_count;   /* repeat: transmissions of each fragment, 1..8 */
	uint32_t listen_before_talk; /* 1: a send waits while the channel is busy (RPD) */
};

/* The listen mission with sharing (paper §IV-B): every robot records `rounds` records, at
 * swarm-wide instants, and broadcasts each band record to the others. */
struct fw_listen_config {
	uint32_t rounds;         /* records per robot, 1..8 */
	uint32_t first_record_ms; /* swarm time of the first record's start */
	uint32_t period_ms;      /* between record starts; > the record and its processing */
	uint32_t timeout_ms;     /* after the last record: done even if records are missing */
	uint32_t share_slot_ms;  /* robots broadcast in turn: robot i's record goes i slots after
				  * the round's record ends (+ processing), at most period / swarm
				  * size each; 0..60000, 0: all at once */
};

/* The inspect mission (missions/inspect.h): robot 0 stands as the reference, the others explore,
 * take each sample's mode values against the reference's records, and at explore_ms compute
 * the damage map. The GP of mode m on board: l = kernels[3m + 1] length_factor, sigma_n /
 * sigma_v = max(kernels[3m + 2] / kernels[3m], noise_floor). */
struct fw_inspect_config {
	float kernels[3 * BANDS_MAX]; /* per mode sigma_v, l (m), sigma_n (the paper's Table I) */
	float length_factor;   /* the paper halves l for detection: 0.5 */
	float noise_floor;     /* sigma_n / sigma_v at least this (0.2); 0: as the kernels say */
	float theta_z;         /* flag cells with z > theta_z (2) */
	uint32_t explore_ms;   /* swarm time: no record ends later; the estimation begins then */
	uint16_t first_ms;     /* swarm time of the reference's first record */
	uint16_t slot_ms;      /* reference: records start at first_ms + k slot_ms */
	uint16_t share_ms;     /* fdd: the reference broadcasts its record again this often */
	uint16_t tile_reach_mm; /* a tile's GP trains on samples up to this far outside it */
	uint8_t estimator;     /* enum fw_estimator */
	uint8_t combine;       /* enum damage_combine */
	uint8_t tile_cells;    /* tiles of tile_cells x tile_cells cells, 1..20 */
	uint8_t tile_points;   /* training points of a tile at most, 1..64 */
};

/*
 * The explore mission (paper §IV-C, §IV-D, Algorithm 1; Stage I of §V): the GP target
 * selection's parameters (float, in the units of swarmfw/gp.h: metres, variances in units of
 * sigma_v^2), the plate the robot must stay on, collision avoidance, and the motion controller
 * (swarmfw/motion.h). Defaults are the paper's values where it gives one.
 */
struct fw_navigation_config {
	float r_t_m;              /* r_t: candidate targets on rings up to this radius */
	float r_e_margin_m;       /* r_e = r_t + r_e_margin_m: samples within r_e train the GP */
	float theta_var;          /* theta_Sigma: a target's variance must exceed this */
	float theta_x_m;          /* theta_x: a target keeps this far from every sample */
	float length_m;           /* l: length scale of the RBF kernel */
	float sigma_v;            /* signal standard deviation of the kernel */
	float sigma_n;            /* noise standard deviation */
	uint32_t wheel_radius_um; /* the wheels, for the odometry */
	uint32_t wheel_base_um;
	uint32_t control_period_us; /* motion control period */
	/* 16 bits where the range allows (RAM: the robot keeps its configuration) */
	uint16_t s_t;             /* s_t: rings and spokes of the candidates, 1..GP_MAX_STEPS */
	uint16_t plate_x_mm;      /* the plate, [0, x] x [0, y] (from the scenario) */
	uint16_t plate_y_mm;
	uint16_t edge_margin_mm;  /* targets keep this far from every edge (the body stays on) */
	uint16_t avoid_range_mm;  /* a ToF range nearer than this is an obstacle (1.5 bodies) */
	uint16_t avoid_drive_min_mm; /* an avoidance drives U(min, max) after its U(-pi, pi) turn */
	uint16_t avoid_drive_max_mm;
	uint16_t avoid_max;       /* avoidances within one navigation step before a replan */
	uint16_t rim_tolerance_mm; /* a range within this of where the rim is expected is the rim */
	uint16_t settle_ms;       /* standing still before a record (the gyro bias is measured) */
	uint16_t arrive_mm;       /* a leg ending this near its target has arrived */
	uint16_t legs_max;        /* legs (turn, drive, fix) toward one target at most */
	uint16_t stuck_max;       /* stuck events in a row that end the exploration (a fault) */
	uint16_t backoff_mm;      /* after a stuck event the robot backs off this far */
	uint16_t fix_timeout_ms;  /* a position request unanswered this long: odometry goes on */
	uint16_t counts_per_rev;  /* encoder counts per wheel revolution */
	uint16_t drive_duty;      /* motor duties, 1..32767: driving straight, turning, the least */
	uint16_t turn_duty;
	uint16_t duty_min;
	uint16_t heading_tolerance_mdeg; /* a turn ends within this of its heading */
	uint16_t stall_timeout_ms; /* a driven wheel that does not turn this long: stuck */
	uint16_t tof_budget_ms;   /* VL53L0X timing budget (every mission), 20..500; 0: profile's */
};

/* Run-time configuration of one robot. fw_config_default() fills the paper's values;
 * fw_init() refuses a configuration that fw_config_check() refuses. */
struct fw_config {
	uint32_t robot_id;   /* unique within the swarm, 0..swarm_size-1 */
	uint32_t swarm_size; /* robots in the swarm, 1..FW_SWARM_MAX */
	uint32_t mission;  /* enum fw_mission_id */
	struct fw_heartbeat_config heartbeat;
	struct fw_imu_config imu;
	struct fw_bands_config bands;
	struct fw_radio_config radio;
	struct fw_listen_config listen;
	struct fw_inspect_config inspect;
	struct fw_navigation_config navigation;
};

/* What a robot is doing; reported by fw_report_get(). */
enum fw_state {
	FW_STATE_RESET = 0,   /* not initialised */
	FW_STATE_RUNNING = 1, /* working */
	FW_STATE_DONE = 2,    /* mission complete; steps do nothing more */
	FW_STATE_FAULT = 3,   /* stopped on a fault; `fault` says which */
};

/* What one fw_step() or fw_irq() asks of its caller. */
struct fw_run {
	uint64_t next_wake_us; /* robot clock; FW_WAKE_NEVER: only an interrupt wakes it */
	uint32_t cycles;       /* SAMD21 CPU cycles the call cost (cost models, bus waits excluded) */
};

struct fw_report {
	uint32_t state;      /* enum fw_state */
	int32_t fault;       /* enum fw_status that caused FW_STATE_FAULT, else FW_OK */
	uint32_t mission;    /* enum fw_mission_id */
	uint32_t phase;      /* index of the current phase in the mission's table */
	const char *phase_name;
	uint32_t degraded;   /* bit FW_DEVICE_x: that device failed and the robot goes on without it */
	int32_t device_fault[FW_DEVICE_COUNT]; /* each device's fault status, FW_OK if none */
	uint32_t heartbeats; /* heartbeats since init */
	uint64_t steps;      /* fw_step() calls since init */
	uint64_t irqs;       /* fw_irq() events since init */
	uint64_t cycles;     /* CPU cycles charged since init, steps and interrupts */
	uint32_t longest_step_cycles; /* the largest charge of one fw_step() */
	uint32_t radio_rx_packets;    /* packets the radio delivered (interrupt path and steps) */
	uint32_t radio_rx_ring_overflows; /* packets lost because the RAM ring was full */
	uint32_t time_beacons;        /* base-station beacons the clock took */
	uint32_t records_held;        /* listen: band records held (own ones included) */
};

struct fw_robot;

/* Bytes a host must allocate for one `struct fw_robot` (8-byte aligned). */
size_t fw_instance_size(void);

/* Identifies the public headers this library was built from (a hash computed by the build). */
const char *fw_abi_id(void);

/* The name of mission `mission` ("heartbeat", "listen", ...), NULL past the last. */
const char *fw_mission_name(uint32_t mission);

void fw_config_default(struct fw_config *cfg);

/*
 * Checks every field. Returns FW_OK, or FW_ERR_CONFIG with *bad_field set to the dotted name
 * of the first field out of range ("imu.record_duration_ms", a string constant), or
 * FW_ERR_INVALID_ARG for a NULL `cfg`. `bad_field` may be NULL.
 */
int32_t fw_config_check(const struct fw_config *cfg, const char **bad_field);

/*
 * Initialises `robot` (of `robot_size` bytes, at least fw_instance_size()) to run with `hal`,
 * which must outlive it. Returns FW_ERR_ABI if the size is too small, FW_ERR_CONFIG for a
 * configuration fw_config_check() refuses. Touches no hardware: that starts at the first step.
 */
int32_t fw_init(struct fw_robot *robot, size_t robot_size, const struct hal *hal,
		const struct fw_config *cfg, uint64_t now_us);

/*
 * Does the work due at `now_us` (which never decreases) and fills `run`. Returns FW_OK while
 * the robot works, or the status of the fault that just stopped it (it then stays in
 * FW_STATE_FAULT and later steps return FW_ERR_FAULT).
 */
int32_t fw_step(struct fw_robot *robot, uint64_t now_us, struct fw_run *run);

/*
 * Interrupt `line` (enum hal_irq_line) fired at `now_us`: records it atomically (safe from an
 * ISR, also against a step it interrupts) and does what cannot wait (the radio's RX FIFO is
 * drained into a RAM ring). `run` gets the cycles it cost; its next_wake_us is `now_us` (an
 * interrupt always asks for a step). `run` may be NULL.
 */
int32_t fw_irq(struct fw_robot *robot, uint8_t line, uint64_t now_us, struct fw_run *run);

int32_t fw_report_get(const struct fw_robot *robot, struct fw_report *report);

/* ---- debug probes (for tests; the mission's results leave through the radio and the log) -- */

/* The robot's messages: its link layer's counters and its clock. */
struct fw_comms_report {
	struct link_stats link;
	struct timesync_state clock;
	uint32_t beacons;    /* time beacons the clock took */
	uint32_t busy_looks; /* sends put off because the channel was busy (listen before talk) */
};

int32_t fw_comms_report_get(const struct fw_robot *robot, struct fw_comms_report *report);

/* What the listen mission measured. */
struct fw_listen_report {
	uint32_t sample_rate_mhz; /* the MPU6050's real sample rate, millihertz */
	uint32_t samples;         /* samples in the record */
	uint32_t nfft;            /* FFT length (the record zero-padded) */
	uint32_t restarts;        /* record restarts after FIFO overflows */
	int32_t mean_raw;         /* the record's mean (gravity and bias), removed before the FFT */
	uint32_t record_bytes;    /* packed size of the band record: what a robot stores and sends */
	uint32_t spectrum_bytes;  /* size of the full one-sided spectrum it replaces */
	uint32_t reduction_ppm;   /* bins kept over bins of the spectrum, parts per million */
	uint64_t record_start_us; /* the FIFO started then; the record's sample 0 follows within a period */
	uint64_t record_end_us;   /* the record is in RAM: the step after the one that read its end */
	uint64_t ready_us;        /* the band record is done: the step after the one that finished it
				   * (ready_us - record_end_us: the CPU time of the processing) */
	/* Per round r < rounds_recorded: the swarm time of the record's sample 0 (its MPU6050
	 * DATA_RDY edge on the synchronised clock), what its band record carries as start_us;
	 * bit r of stamps_exact: from the edge (else estimated, within half a sample period). */
	uint64_t first_sample_swarm_us[FW_LISTEN_ROUNDS_MAX];
	uint32_t rounds_recorded;
	uint32_t stamps_exact;
};

/*
 * The listen mission's result: its report and, if `bands` is not NULL, the band record.
 * FW_ERR_STATE until the record has been processed.
 */
int32_t fw_listen_report_get(const struct fw_robot *robot, struct fw_listen_report *report,
			     struct bands_record *bands);

/* What the inspect mission did (robot 0, the reference: `reference` 1 and its two counters). */
struct fw_inspect_report {
	uint32_t reference;           /* 1: the reference robot */
	uint32_t reference_records;   /* reference: records taken */
	uint32_t reference_broadcasts; /* reference: band records broadcast (fdd: the one, again) */
	uint32_t reference_records_heard; /* rover: the reference's band records heard */
	uint32_t samples_valued;      /* own samples with mode values */
	uint32_t samples_unvalued;    /* own samples shared without (the reference record missed) */
	uint32_t samples_held;        /* samples in the store, own and heard */
	uint32_t samples_dropped;     /* refused by the full store */
	uint32_t samples_refused;     /* another mode count */
	uint32_t samples_late;        /* heard after the estimation began */
	uint32_t values_failed;       /* reference records that could not be used */
	int32_t last_values_status;   /* the last modal job's status */
	int32_t last_dt_us;           /* its timing correction */
	int32_t last_imag_ppm;        /* Im / Re of its first mode, ppm (near 0: a real mode) */
	int32_t est_status;           /* FW_ERR_BUSY until the map is done; FW_OK; the failure */
	uint32_t samples_used;        /* samples with values the map came from */
	uint32_t tiles;               /* per pass */
	uint32_t points_min;          /* training points of a tile, smallest and largest */
	uint32_t points_max;
	uint32_t passes_done;
	uint32_t cells;
	uint32_t cells_flagged;
	float mean_d;                 /* of D over the cells; the threshold mean + theta_z std */
	float std_d;
	float threshold;
	float max_d;
	uint32_t map_sent;            /* 1: the base station acknowledged the map */
	uint64_t est_start_us;        /* the estimation's first and last step (robot clock) */
	uint64_t est_end_us;
};

/* The inspect mission's report. FW_ERR_STATE for another mission. */
int32_t fw_inspect_report_get(const struct fw_robot *robot, struct fw_inspect_report *report);

/* The map of a rover (bit (j cells_x + i) % 8 of byte / 8, as MSG_TYPE_DETECTION_MAP carries
 * it) into flags[0..bytes). FW_ERR_STATE before the map is done or for the reference;
 * FW_ERR_INVALID_ARG for NULL or too few bytes. */
int32_t fw_inspect_flags_get(const struct fw_robot *robot, uint8_t *flags, uint32_t bytes);

/* Tests and the host's score map: the map's pass 1 writes D of every cell to d[i cells_y + j]
 * (count floats, the grid's cells). Set before the estimation begins; the buffer must outlive
 * it. FW_ERR_STATE for another mission or the reference. */
int32_t fw_inspect_debug_d_out(struct fw_robot *robot, float *d, uint32_t count);

/* Bytes of the arena the estimation needs at most for a grid of `cells` cells. */
uint32_t fw_inspect_arena_bytes(const struct fw_config *cfg, uint32_t cells);
/* What the explore mission did (counters since init) and where it stands. */
struct fw_explore_report {
	uint32_t samples_taken;    /* own samples recorded, processed and broadcast */
	uint32_t samples_received; /* others' samples heard */
	uint32_t samples_held;     /* positions in the store (own and received) */
	uint32_t samples_dropped;  /* positions the full store could not keep */
	uint32_t avoidances;       /* avoidance manoeuvres (an obstacle within avoid_range_mm) */
	uint32_t replans;          /* navigation steps given up (avoid_max reached, target taken) */
	uint32_t stuck_events;     /* stalls and legs that did not move the robot */
	uint32_t legs;             /* legs driven (turn, drive, fix) */
	uint32_t fixes;            /* position replies taken */
	uint32_t fix_timeouts;     /* position requests given up (odometry went on) */
	uint32_t selections;       /* GP target selections run */
	uint32_t done;             /* 1: no target remains, the exploration is over */
	int32_t x_mm;              /* the pose estimate: last fix and odometry since */
	int32_t y_mm;
	int32_t heading_cdeg;      /* hundredths of a degree, -18000..17999 */
	int32_t target_x_mm;       /* the current target (valid once a selection found one) */
	int32_t target_y_mm;
	float last_variance;       /* posterior variance at the last target chosen */
	float last_max_variance;   /* largest candidate variance of the last selection */
	uint32_t last_n_train;     /* training points of the last selection */
	uint32_t last_attempt;     /* 1: radii as configured, 2: doubled */
	int32_t last_status;       /* enum fw_status of the last selection (FW_OK: a target) */
	int32_t last_xk_x_um;      /* x_k of the last selection: where the robot stood, um */
	int32_t last_xk_y_um;
	uint32_t last_store_count; /* store positions at the last selection (the first ones) */
};

/* The explore mission's counters. FW_ERR_STATE for another mission. */
int32_t fw_explore_report_get(const struct fw_robot *robot, struct fw_explore_report *report);

/* Sample position `index` (0 .. samples_held - 1) of the store, mm. FW_ERR_INVALID_ARG past
 * the end; FW_ERR_STATE for another mission. */
int32_t fw_explore_sample_get(const struct fw_robot *robot, uint32_t index, int16_t *x_mm,
			      int16_t *y_mm);

#endif /* SWARMFW_FW_H */
