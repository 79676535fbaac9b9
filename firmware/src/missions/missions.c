/* The table of missions, by enum fw_mission_id. */
#include "missions/mission.h"

#include <stddef.h>

#include "swarmfw/fw.h"

static const struct fw_mission *const missions[FW_MISSION_COUNT] = {
	[FW_MISSION_HEARTBEAT] = &fw_mission_heartbeat,
	[FW_MISSION_LISTEN] = &fw_mission_listen,
	[FW_MISSION_EXPLORE] = &fw_mission_explore,
	[FW_MISSION_INSPECT] = &fw_mission_inspect,
};

const struct fw_mission *fw_mission_get(uint32_t id)
{
	return id < FW_MISSION_COUNT ? missions[id] : NULL;
}

const char *fw_mission_name(uint32_t mission)
{
	const struct fw_mission *m = fw_mission_get(mission);

	return m != NULL ? m->name : NULL;
}
