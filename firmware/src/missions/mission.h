/*
 * Missions as const tables of phases (the state-machine idiom of STYLE.md, after Zephyr's SMF):
 * each phase has an entry action and a step that returns stay, next or done, or a negative
 * status when the phase failed, and lowers the wake-up time it needs. The robot (core/fw.c)
 * runs the current phase once per fw_step(), moves to the next one on FW_PHASE_NEXT and stops
 * the mission on FW_PHASE_DONE.
 *
 * Fault policy: `needs` names the devices (1u << FW_DEVICE_x) without which the phase cannot
 * work; a failure of one of them (before or during the phase) stops the robot with that
 * device's status. A failure of any other device degrades the robot: it goes on without it and
 * reports it (fw_report.degraded).
 */
#ifndef SWARMFW_MISSIONS_MISSION_H
#define SWARMFW_MISSIONS_MISSION_H

#include <stdbool.h>
#include <stdint.h>

#include "swarmfw/link.h"
#include "swarmfw/msg.h"
#include "swarmfw/work.h"

struct fw_robot;
struct fw_config;

enum fw_phase_verdict {
	FW_PHASE_STAY = 0, /* not finished: call again (at ctx.wake_us, or on an interrupt) */
	FW_PHASE_NEXT = 1, /* finished: go on with phase ctx.next */
	FW_PHASE_DONE = 2, /* the mission is complete */
};

#define FW_NEEDS(device) (1u << (device))

/* What one run of a phase step gets and gives back. */
struct fw_phase_ctx {
	struct work_budget *work; /* CPU the phase may spend on kernels in this step */
	uint32_t irq_bits;        /* interrupt lines (1u << HAL_IRQ_x) that fired since the last step */
	uint64_t wake_us;         /* in: FW_WAKE_NEVER; the phase lowers it */
	uint32_t next;            /* in: the table's next phase; the phase may choose another */
};

struct fw_phase {
	const char *name;
	uint32_t needs; /* FW_NEEDS() of the devices the phase cannot do without */
	uint32_t next;  /* index of the phase that follows FW_PHASE_NEXT */
	bool ranging;   /* the ToF sensors range during the phase (they boot regardless) */
	/* Runs once when the phase begins; FW_OK or the status that fails it. NULL: none. */
	int32_t (*entry)(struct fw_robot *robot, uint64_t now_us);
	/* An enum fw_phase_verdict, or a negative status: the phase failed. */
	int32_t (*step)(struct fw_robot *robot, uint64_t now_us, struct fw_phase_ctx *ctx);
};

struct fw_mission {
	const char *name;
	const struct fw_phase *phases;
	uint32_t phase_count;
	/* Prepares the mission's state in the robot; no bus traffic. NULL: nothing to prepare. */
	int32_t (*init)(struct fw_robot *robot);
	/* A complete message from the inbox (time beacons excepted: the robot's clock takes
	 * them). `raw` stays valid until the call returns. NULL: the mission ignores messages. */
	void (*on_message)(struct fw_robot *robot, const struct link_message *raw,
			   const struct msg *m, uint64_t now_us);
};

/* Whether a position (mm) lies on the configured plate or off it by at most FW_FIX_MARGIN_MM:
 * a position reply elsewhere names no place the robot can stand, and is refused. */
bool fw_position_on_plate(const struct fw_config *cfg, int32_t x_mm, int32_t y_mm);

/* The mission of id `id` (enum fw_mission_id), NULL for an unknown id. */
const struct fw_mission *fw_mission_get(uint32_t id);

extern const struct fw_mission fw_mission_heartbeat;
extern const struct fw_mission fw_mission_listen;
extern const struct fw_mission fw_mission_explore;
extern const struct fw_mission fw_mission_inspect;

#endif /* SWARMFW_MISSIONS_MISSION_H */
