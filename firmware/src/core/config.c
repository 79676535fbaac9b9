/* Defaults and range checks of struct fw_config: the one place that says what is valid. */
#include "swarmfw/fw.h"

#include <stddef.h>
#include <string.h>

#include "missions/inspect.h"
#include "missions/listen.h"
#include "swarmfw/damage_map.h"
#include "swarmfw/config.h"
#include "swarmfw/fft.h"
#include "swarmfw/gp.h"
#include "swarmfw/link.h"
#include "swarmfw/mpu6050.h"
#include "swarmfw/nrf24l01.h"
#include "swarmfw/status.h"


/* The paper's choices (§IV-A, §V-III): 400 Hz for 15 s, bands of 10 Hz around 17 and 90 Hz. */
void fw_config_default(struct fw_config *cfg)
{
	if (cfg == NULL) {
		return;
	}
	*cfg = (struct fw_config){
		.robot_id = 0,
		.swarm_size = 1u,
		.mission = FW_MISSION_LISTEN,
		.heartbeat = {.period_us = 1000000u, .log = 0u, .limit = 0u},
		.imu = {.sample_rate_hz = 400u, .dlpf_cfg = 1u, .accel_range = MPU6050_ACCEL_2G,
			.record_duration_ms = 15000u},
		.bands = {.count = 2u, .centre_mhz = {17000u, 90000u}, .width_mhz = {10000u, 10000u}},
		.radio = {.channel = 76u, .data_rate = NRF24L01_RATE_1MBPS, .retries = 5u,
			  .retry_delay_us = 500u, .repair = LINK_REPAIR_NACK, .repeat_count = 2u,
			  .listen_before_talk = 1u},
		.listen = {.rounds = 3u, .first_record_ms = 3000u,
			   .period_ms = 16000u, .timeout_ms = 10000u, .share_slot_ms = 500u},
		/* Table I's kernels, l halved, sigma_n / sigma_v at least 0.2 (docs/estimation.md) */
		.inspect = {.kernels = {104.4f, 0.245f, 4.82e-5f, 40.51f, 0.149f, 4.56e-5f},
			    .length_factor = 0.5f, .noise_floor = 0.2f, .theta_z = 2.0f,
			    .explore_ms = 300000u, .first_ms = 3000u, .slot_ms = 16000u,
			    .share_ms = 2000u, .tile_reach_mm = 300u,
			    .estimator = FW_ESTIMATOR_REFERENCE, .combine = DAMAGE_COMBINE_SUM,
			    .tile_cells = 10u, .tile_points = 64u},
		/* §V Stage I-III: r_t = 0.15 m, r_e = r_t + 0.1 m, s_t = 10, theta_x = 0.01 m,
		 * l = 0.1 m, sigma_v = 1, sigma_n = 0.01, theta_Sigma = 0.025 (Stage II); §IV-D:
		 * 1.5 body lengths (60 mm), U(0.05, 0.2) m, five avoidances. The robot's geometry is
		 * host/robot_params.toml's; the rest are this firmware's choices. */
		.navigation = {.r_t_m = 0.15f, .r_e_margin_m = 0.1f, .s_t = 10u, .theta_var = 0.025f,
			       .theta_x_m = 0.01f, .length_m = 0.1f, .sigma_v = 1.0f, .sigma_n = 0.01f,
			       .plate_x_mm = 1000u, .plate_y_mm = 1000u, .edge_margin_mm = 50u,
			       .avoid_range_mm = 90u, .avoid_drive_min_mm = 50u,
			       .avoid_drive_max_mm = 200u, .avoid_max = 5u, .rim_tolerance_mm = 40u,
			       .settle_ms = 500u, .arrive_mm = 5u, .legs_max = 3u, .stuck_max = 5u,
			       .backoff_mm = 40u, .fix_timeout_ms = 1000u, .wheel_radius_um = 6000u,
			       .wheel_base_um = 36000u, .counts_per_rev = 12u,
			       .control_period_us = 100000u, .drive_duty = 29491u, .turn_duty = 16384u,
			       .duty_min = 8192u, .heading_tolerance_mdeg = 2000u,
			       .stall_timeout_ms = 2000u, .tof_budget_ms = 200u},
	};
}

static int32_t config_field_bad(const char **bad_field, const char *name)
{
	if (bad_field != NULL) {
		*bad_field = name;
	}
	return FW_ERR_CONFIG;
}

static int32_t heartbeat_check(const struct fw_heartbeat_config *hb, const char **bad_field)
{
	if (hb->period_us < 1000u || hb->period_us > 60000000u) {
		return config_field_bad(bad_field, "heartbeat.period_us");
	}
	if (hb->log > 1u) {
		return config_field_bad(bad_field, "heartbeat.log");
	}
	return FW_OK;
}

static int32_t imu_check(const struct fw_imu_config *imu, struct mpu6050_rate *rate,
			 const char **bad_field)
{
	if (imu->sample_rate_hz < 4u || imu->sample_rate_hz > 8000u) {
		return config_field_bad(bad_field, "imu.sample_rate_hz");
	}
	if (imu->dlpf_cfg > 6u) { /* 7 is reserved [RM 4.3] */
		return config_field_bad(bad_field, "imu.dlpf_cfg");
	}
	if (imu->accel_range > MPU6050_ACCEL_16G) {
		return config_field_bad(bad_field, "imu.accel_range");
	}
	if (mpu6050_rate_compute(imu->sample_rate_hz, (uint8_t)imu->dlpf_cfg, rate) != FW_OK) {
		return config_field_bad(bad_field, "imu.sample_rate_hz");
	}
	return FW_OK;
}

/* The record must fit the pipeline's largest FFT at the real sample rate. */
static int32_t record_check(const struct fw_config *cfg, const struct mpu6050_rate *rate,
			    const char **bad_field)
{
	uint32_t samples = fw_record_samples(cfg, rate);

	if (cfg->imu.record_duration_ms == 0u || samples < DSP_FFT_MIN_SAMPLES ||
	    samples > DSP_RECORD_MAX_SAMPLES) {
		return config_field_bad(bad_field, "imu.record_duration_ms");
	}
	return FW_OK;
}

/* Every band lies inside 0..Nyquist of the rate the IMU really runs at, and the plan the
 * missions will make exists: each band at least one bin, at most BANDS_MAX_BINS_PER_BAND. */
static int32_t bands_check(const struct fw_config *cfg, const struct mpu6050_rate *rate,
			   const char **bad_field)
{
	const struct fw_bands_config *b = &cfg->bands;
	struct bands_plan plan;
	uint32_t nfft = 0;

	if (b->count < 1u || b->count > BANDS_MAX) {
		return config_field_bad(bad_field, "bands.count");
	}
	for (uint32_t i = 0; i < b->count; i++) {
		if (b->centre_mhz[i] == 0u) {
			return config_field_bad(bad_field, "bands.centre_mhz");
		}
		if (b->width_mhz[i] == 0u || b->width_mhz[i] / 2u > b->centre_mhz[i]) {
			return config_field_bad(bad_field, "bands.width_mhz");
		}
		uint64_t top_mhz = (uint64_t)b->centre_mhz[i] + b->width_mhz[i] / 2u;
		if (2u * top_mhz >= rate->rate_mhz) {
			return config_field_bad(bad_field, "bands.centre_mhz");
		}
	}
	if (fw_bands_plan_make(cfg, rate, &plan, &nfft) != FW_OK) {
		return config_field_bad(bad_field, "bands.width_mhz");
	}
	return FW_OK;
}

/* The radio driver judges its own fields; its names are mapped onto the configuration's. */
static int32_t radio_check(const struct fw_config *cfg, const char **bad_field)
{
	static const struct {
		const char *driver;
		const char *config;
	} names[] = {
		{"channel", "radio.channel"},
		{"data_rate", "radio.data_rate"},
		{"retries", "radio.retries"},
		{"retry_delay_us", "radio.retry_delay_us"},
	};
	const struct fw_radio_config *r = &cfg->radio;
	struct nrf24l01_config radio;
	const char *bad = NULL;

	/* Wider than the driver's fields: refused before they are narrowed. */
	if (r->channel > 0xFFu) {
		return config_field_bad(bad_field, "radio.channel");
	}
	if (r->data_rate > 0xFFu) {
		return config_field_bad(bad_field, "radio.data_rate");
	}
	if (r->retries > 0xFFu) {
		return config_field_bad(bad_field, "radio.retries");
	}
	if (r->retry_delay_us > 0xFFFFu) {
		return config_field_bad(bad_field, "radio.retry_delay_us");
	}
	nrf24l01_config_default(&radio);
	radio.channel = (uint8_t)r->channel;
	radio.data_rate = (uint8_t)r->data_rate;
	radio.retries = (uint8_t)r->retries;
	radio.retry_delay_us = (uint16_t)r->retry_delay_us;
	if (nrf24l01_config_check(&radio, &bad) == FW_OK) {
		return FW_OK;
	}
	for (size_t i = 0; i < sizeof(names) / sizeof(names[0]); i++) {
		if (bad != NULL && strcmp(bad, names[i].driver) == 0) {
			return config_field_bad(bad_field, names[i].config);
		}
	}
	return config_field_bad(bad_field, "radio");
}

static int32_t link_check(const struct fw_radio_config *r, const char **bad_field)
{
	struct link_config link;

	if (r->repair > LINK_REPAIR_NACK) {
		return config_field_bad(bad_field, "radio.repair");
	}
	link_config_default(&link);
	link.repeat_count = (uint8_t)(r->repeat_count > 0xFFu ? 0u : r->repeat_count);
	if (link_config_check(&link, NULL) != FW_OK) {
		return config_field_bad(bad_field, "radio.repeat_count");
	}
	if (r->listen_before_talk > 1u) {
		return config_field_bad(bad_field, "radio.listen_before_talk");
	}
	return FW_OK;
}

/* A listen round must have room for its record and its processing before the next begins. */
#define LISTEN_PROCESSING_MARGIN_MS 500u

static int32_t listen_check(const struct fw_config *cfg, const char **bad_field)
{
	const struct fw_listen_config *l = &cfg->listen;

	if (l->rounds < 1u || l->rounds > FW_LISTEN_ROUNDS_MAX) {
		return config_field_bad(bad_field, "listen.rounds");
	}
	if (l->first_record_ms > 3600000u) {
		return config_field_bad(bad_field, "listen.first_record_ms");
	}
	if (l->period_ms > 3600000u ||
	    l->period_ms < cfg->imu.record_duration_ms + LISTEN_PROCESSING_MARGIN_MS) {
		return config_field_bad(bad_field, "listen.period_ms");
	}
	if (l->timeout_ms > 3600000u) {
		return config_field_bad(bad_field, "listen.timeout_ms");
	}
	if (l->share_slot_ms > 60000u) {
		return config_field_bad(bad_field, "listen.share_slot_ms");
	}
	return FW_OK;
}

/* The inspect mission: a reference robot (robot 0) and at least one rover; a GP that the
 * damage map takes (damage_config_check); slots that hold a record. */
static int32_t inspect_check(const struct fw_config *cfg, const char **bad_field)
{
	const struct fw_inspect_config *c = &cfg->inspect;

	if (c->estimator >= FW_ESTIMATOR_COUNT) {
		return config_field_bad(bad_field, "inspect.estimator");
	}
	if (cfg->mission != FW_MISSION_INSPECT) {
		return FW_OK; /* the rest depends on the record and the bands: checked when used */
	}
	if (cfg->swarm_size < 2u) {
		return config_field_bad(bad_field, "swarm_size"); /* robot 0 is the reference */
	}
	if (c->slot_ms < cfg->imu.record_duration_ms + LISTEN_PROCESSING_MARGIN_MS) {
		return config_field_bad(bad_field, "inspect.slot_ms");
	}
	if (c->share_ms < 100u) {
		return config_field_bad(bad_field, "inspect.share_ms");
	}
	if (c->explore_ms > 86400000u) {
		return config_field_bad(bad_field, "inspect.explore_ms");
	}
	if (!(c->length_factor > 0.0f && c->length_factor <= 10.0f)) {
		return config_field_bad(bad_field, "inspect.length_factor");
	}
	if (!(c->noise_floor >= 0.0f && c->noise_floor <= 16.0f)) {
		return config_field_bad(bad_field, "inspect.noise_floor");
	}
	for (uint32_t m = 0; m < cfg->bands.count && m < BANDS_MAX; m++) {
		const float *k = &c->kernels[3u * m];
		if (!(k[0] > 0.0f && k[0] < 1e30f && k[1] > 0.0f && k[1] < 1e3f && k[2] > 0.0f &&
		      k[2] < 1e30f)) {
			return config_field_bad(bad_field, "inspect.kernels");
		}
	}
	struct damage_config dc;
	fw_inspect_damage_config(cfg, &dc);
	for (uint32_t m = 0; m < dc.modes && m < BANDS_MAX; m++) {
		if (dc.noise_ratio[m] > 0.0f && c->tile_points > tgp_points_max(dc.noise_ratio[m])) {
			return config_field_bad(bad_field, "inspect.tile_points"); /* Q62: fewer */
		}
	}
	const char *bad = NULL;
	if (damage_config_check(&dc, &bad) != FW_OK) {
		if (bad != NULL && strcmp(bad, "length_um") == 0) {
			return config_field_bad(bad_field, "inspect.kernels");
		}
		if (bad != NULL && strcmp(bad, "noise_ratio") == 0) {
			return config_field_bad(bad_field, "inspect.noise_floor");
		}
		if (bad != NULL && strcmp(bad, "combine") == 0) {
			return config_field_bad(bad_field, "inspect.combine");
		}
		if (bad != NULL && strcmp(bad, "theta_z") == 0) {
			return config_field_bad(bad_field, "inspect.theta_z");
		}
		if (bad != NULL && strcmp(bad, "tile_cells") == 0) {
			return config_field_bad(bad_field, "inspect.tile_cells");
		}
		if (bad != NULL && strcmp(bad, "tile_reach_um") == 0) {
			return config_field_bad(bad_field, "inspect.tile_reach_mm");
		}
		return config_field_bad(bad_field, "inspect.tile_points");
	}
	return FW_OK;
}

static bool finite_positive(float v)
{
	return v > 0.0f && v < 1e30f; /* NaN fails both */
}

static bool in_range(uint32_t v, uint32_t lo, uint32_t hi)
{
	return v >= lo && v <= hi;
}

/* The GP selection's parameters, as gp_select_job_begin() will judge them. */
static int32_t navigation_gp_check(const struct fw_navigation_config *n, const char **bad_field)
{
	const struct gp_kernel kernel = {.sigma_v = n->sigma_v, .length_m = n->length_m,
					 .sigma_n = n->sigma_n};

	if (!finite_positive(n->r_t_m)) {
		return config_field_bad(bad_field, "navigation.r_t_m");
	}
	if (!(n->r_e_margin_m >= 0.0f && n->r_e_margin_m < 1e30f)) {
		return config_field_bad(bad_field, "navigation.r_e_margin_m");
	}
	if (!in_range(n->s_t, 1u, GP_MAX_STEPS)) {
		return config_field_bad(bad_field, "navigation.s_t");
	}
	if (!(n->theta_var >= 0.0f && n->theta_var < 1e30f)) {
		return config_field_bad(bad_field, "navigation.theta_var");
	}
	if (!(n->theta_x_m >= 0.0f && n->theta_x_m < 1e30f)) {
		return config_field_bad(bad_field, "navigation.theta_x_m");
	}
	if (!finite_positive(n->sigma_v)) {
		return config_field_bad(bad_field, "navigation.sigma_v");
	}
	if (!finite_positive(n->length_m)) {
		return config_field_bad(bad_field, "navigation.length_m");
	}
	if (gp_kernel_check(&kernel) != FW_OK) {
		return config_field_bad(bad_field, "navigation.sigma_n");
	}
	/* the selection's reach (both attempts) must lie within the GP's range of length scales */
	const float r_e = n->r_t_m + n->r_e_margin_m;
	const float reach = 2.0f * (r_e > n->r_t_m + n->theta_x_m ? r_e : n->r_t_m + n->theta_x_m);
	if (!(reach < (float)(GP_MAX_RANGE_LENGTHS / 2) * n->length_m) || reach > 30.0f) {
		return config_field_bad(bad_field, n->r_e_margin_m > n->theta_x_m
						   ? "navigation.r_e_margin_m" : "navigation.r_t_m");
	}
	return FW_OK;
}

#define NAV_U32(field, lo, hi) {"navigation." #field, offsetof(struct fw_navigation_config, field), 4u, lo, hi}
#define NAV_U16(field, lo, hi) {"navigation." #field, offsetof(struct fw_navigation_config, field), 2u, lo, hi}

static int32_t navigation_check(const struct fw_navigation_config *n, const char **bad_field)
{
	static const struct {
		const char *name;
		size_t offset;
		uint32_t size;
		uint32_t lo;
		uint32_t hi;
	} fields[] = {
		NAV_U32(wheel_radius_um, 100u, 1000000u),
		NAV_U32(wheel_base_um, 1000u, 1000000u),
		NAV_U32(control_period_us, 1000u, 1000000u),
		/* the sample store keeps int16 mm: plates up to 32 m */
		NAV_U16(plate_x_mm, 100u, 32000u),
		NAV_U16(plate_y_mm, 100u, 32000u),
		NAV_U16(avoid_range_mm, 1u, 2000u),
		NAV_U16(avoid_drive_min_mm, 0u, 2000u),
		NAV_U16(avoid_drive_max_mm, 0u, 2000u),
		NAV_U16(avoid_max, 1u, 100u),
		NAV_U16(rim_tolerance_mm, 0u, 1000u),
		NAV_U16(settle_ms, 0u, 60000u),
		NAV_U16(arrive_mm, 1u, 1000u),
		NAV_U16(legs_max, 1u, 100u),
		NAV_U16(stuck_max, 1u, 1000u),
		NAV_U16(backoff_mm, 0u, 1000u),
		NAV_U16(fix_timeout_ms, 100u, 60000u),
		NAV_U16(counts_per_rev, 1u, 10000u),
		NAV_U16(drive_duty, 1u, 32767u),
		NAV_U16(turn_duty, 1u, 32767u),
		NAV_U16(duty_min, 0u, 32767u),
		NAV_U16(heading_tolerance_mdeg, 1u, 45000u),
		NAV_U16(stall_timeout_ms, 1u, 60000u),
	};
	int32_t rc = navigation_gp_check(n, bad_field);
	if (rc != FW_OK) {
		return rc;
	}
	for (size_t i = 0; i < sizeof(fields) / sizeof(fields[0]); i++) {
		const uint8_t *at = (const uint8_t *)n + fields[i].offset;
		uint32_t v = 0u;
		if (fields[i].size == 4u) {
			memcpy(&v, at, sizeof(v));
		} else {
			uint16_t v16 = 0u;
			memcpy(&v16, at, sizeof(v16));
			v = v16;
		}
		if (!in_range(v, fields[i].lo, fields[i].hi)) {
			return config_field_bad(bad_field, fields[i].name);
		}
	}
	if (n->avoid_drive_min_mm > n->avoid_drive_max_mm) {
		return config_field_bad(bad_field, "navigation.avoid_drive_min_mm");
	}
	if (2u * n->edge_margin_mm >= n->plate_x_mm || 2u * n->edge_margin_mm >= n->plate_y_mm) {
		return config_field_bad(bad_field, "navigation.edge_margin_mm");
	}
	if (n->duty_min > n->drive_duty || n->duty_min > n->turn_duty) {
		return config_field_bad(bad_field, "navigation.duty_min");
	}
	if (n->tof_budget_ms != 0u && !in_range(n->tof_budget_ms, 20u, 500u)) {
		return config_field_bad(bad_field, "navigation.tof_budget_ms");
	}
	if ((uint64_t)n->stall_timeout_ms * 1000u <= n->control_period_us) {
		return config_field_bad(bad_field, "navigation.stall_timeout_ms");
	}
	return FW_OK;
}

int32_t fw_config_check(const struct fw_config *cfg, const char **bad_field)
{
	struct mpu6050_rate rate;

	if (cfg == NULL) {
		return FW_ERR_INVALID_ARG;
	}
	if (cfg->swarm_size < 1u || cfg->swarm_size > FW_SWARM_MAX) {
		return config_field_bad(bad_field, "swarm_size");
	}
	if (cfg->robot_id >= cfg->swarm_size) {
		return config_field_bad(bad_field, "robot_id");
	}
	if (cfg->mission >= FW_MISSION_COUNT) {
		return config_field_bad(bad_field, "mission");
	}
	int32_t rc = heartbeat_check(&cfg->heartbeat, bad_field);
	if (rc == FW_OK) {
		rc = imu_check(&cfg->imu, &rate, bad_field);
	}
	if (rc == FW_OK) {
		rc = record_check(cfg, &rate, bad_field);
	}
	if (rc == FW_OK) {
		rc = bands_check(cfg, &rate, bad_field);
	}
	if (rc == FW_OK) {
		rc = radio_check(cfg, bad_field);
	}
	if (rc == FW_OK) {
		rc = link_check(&cfg->radio, bad_field);
	}
	if (rc == FW_OK) {
		rc = listen_check(cfg, bad_field);
	}
	if (rc == FW_OK) {
		rc = navigation_check(&cfg->navigation, bad_field);
	}
	if (rc == FW_OK) {
		rc = inspect_check(cfg, bad_field);
	}
	if (rc == FW_OK && bad_field != NULL) {
		*bad_field = NULL;
	}
	return rc;
}
