/*
 * The definition of one robot's state. Internal: only firmware sources and the target's
 * main() (which owns the one static instance) include it; the host sees an opaque block of
 * fw_instance_size() bytes.
 */
#ifndef SWARMFW_CORE_ROBOT_H
#define SWARMFW_CORE_ROBOT_H

#include <stdbool.h>
#include <stdint.h>

#include "core/comms.h"
#include "core/devices.h"
#include "core/heartbeat.h"
#include "core/irq.h"
#include "missions/explore.h"
#include "missions/inspect.h"
#include "missions/listen.h"
#include "missions/mission.h"
#include "swarmfw/arena.h"
#include "swarmfw/config.h"
#include "swarmfw/fw.h"
#include "swarmfw/hal.h"
#include "swarmfw/work.h"

/* What the robot's CPU has spent. */
struct fw_cpu {
	struct work_budget work;      /* the current step's kernel budget and charge */
	uint64_t total_cycles;        /* steps and interrupts since init */
	uint32_t longest_step_cycles;
};

struct fw_robot {
	uint32_t magic; /* FW_ROBOT_MAGIC once initialised: catches an uninitialised handle */
	struct fw_config cfg;
	struct hal hal;
	uint32_t state; /* enum fw_state */
	int32_t fault;
	uint64_t steps;
	uint64_t irqs;
	uint64_t last_now_us;
	struct fw_irq_pending irq;
	struct fw_cpu cpu;
	struct fw_devices dev;
	struct fw_comms comms;
	struct fw_heartbeat heartbeat;
	const struct fw_mission *mission;
	uint32_t phase;          /* index into mission->phases */
	bool phase_entered;      /* the current phase's entry has run */
	bool started;            /* the first step has run (entropy read, link seeded) */
	uint32_t degraded;       /* FW_DEVICE_x bits: failed, and the robot goes on without them */
	union {
		struct fw_listen listen;   /* FW_MISSION_LISTEN */
		struct fw_explore explore; /* FW_MISSION_EXPLORE */
		struct fw_inspect inspect; /* FW_MISSION_INSPECT (a rover's explore state first) */
	} m;
	/* The record, then its spectrum in place; later the GP's matrices (they never coexist). */
	struct arena arena;
	uint64_t arena_mem[PIPELINE_ARENA_BYTES / sizeof(uint64_t)];
};

#define FW_ROBOT_MAGIC 0x53574d52u /* "SWMR" */

#endif /* SWARMFW_CORE_ROBOT_H */
