/* The table of missions, by enum fw_mission_id. */
#include "missions/mission.h"

#include <stddef.h>

#include "swarmfw/config.h"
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

bool fw_position_on_plate(const struct fw_config *cfg, int32_t x_mm, int32_t y_mm)
{
	const int64_t m = FW_FIX_MARGIN_MM;

	return (int64_t)x_mm >= -m && (int64_t)y_mm >= -m &&
	       (int64_t)x_mm <= (int64_t)cfg->navigation.plate_x_mm + m &&
	       (int64_t)y_mm <= (int64_t)cfg->navigation.plate_y_mm + m;
}
