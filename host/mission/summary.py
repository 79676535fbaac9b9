"""The text a run prints."""

from __future__ import annotations

from host.mission.results import RunResult


def _worst(errors: list[int]) -> str:
    return str(max(abs(e) for e in errors)) if errors else "-"


def _factor(x: float | None) -> str:
    """A real-time factor as people read it: 66x, 1.5x, 0.21x."""
    if x is None or x != x:
        return "-"
    return f"{x:,.0f}x" if x >= 10 else f"{x:.2g}x"


def format_summary(result: RunResult) -> str:
    states: dict[str, int] = {}
    for report in result.robot_reports:
        states[report["state"]] = states.get(report["state"], 0) + 1
    lines = [
        f"robots          {result.robots} ({', '.join(f'{n} {s}' for s, n in sorted(states.items()))})",
        f"seed            {result.seed}",
        f"simulated time  {result.sim_time_s:.3f} s",
        f"wall time       {result.wall_time_s:.3f} s running ({_factor(result.realtime_factor)} real "
        f"time), {result.wall_total_s:.3f} s with the plate and the setup",
        f"firmware steps  {result.firmware_steps}",
    ]
    if result.plate:
        lines.append("plate modes     " + ", ".join(f"{f:.2f} Hz" for f in result.plate["dominant_modes_hz"])
                     + " (dominant under uniform excitation)")
    if result.robot_results:
        lines.append("robot  position (m)    rate (Hz)  band peaks (Hz)     band SNR (dB)  processing (ms)"
                     "  held  sync (µs)")
        for r in result.robot_results:
            where = f"({r['position_m'][0]:.2f}, {r['position_m'][1]:.2f})"
            if "band_peaks_hz" not in r:
                lines.append(f"{r['robot_id']:>5}  {where:<14}  {r['state']} {r['fault']}")
                continue
            peaks = ", ".join(f"{p:.2f}" for p in r["band_peaks_hz"])
            snrs = ", ".join("exact" if s is None else f"{s:.1f}" for s in r["band_snr_db"])
            lines.append(f"{r['robot_id']:>5}  {where:<14}  {r['sample_rate_hz']:9.3f}  {peaks:<18}  "
                         f"{snrs:<13}  {r['processing_s'] * 1e3:15.1f}  {r.get('records_held', 0):>4}  "
                         f"{_worst(r.get('sync_errors_us', [])):>9}")
    if result.exploration:
        e = result.exploration
        lines.append(f"exploration     {e['samples_total']} samples ({', '.join(map(str, e['samples_per_robot']))}), "
                     f"max GP variance {e['max_variance_final']:.3f}, {e['avoidance_manoeuvres']} avoidances, "
                     f"{e['replans']} replans, {e['stuck_events']} stuck, {e['body_overlaps']} overlaps, "
                     f"closest to the edge {1000 * (e['min_edge_distance_m'] or 0):.1f} mm")
        for r in e["robots"]:
            pose = r["final_pose"]
            battery = r["battery_end_fraction"]
            lines.append(f"robot {r['robot_id']:>3}       {r['samples']:3d} samples, {r['distance_m']:.2f} m, "
                         f"battery {100 * battery:.0f} %, at ({pose['x_m']:.3f}, {pose['y_m']:.3f}) m"
                         + (" (exploration done)" if r["exploration_done"] else "")
                         + (f", browned out at {r['brownout_s']:.1f} s" if r["brownout_s"] is not None else ""))
    if result.completeness_min is not None:
        records = sum(len(r.get("sync_errors_us", [])) for r in result.robot_results)
        expected = result.config.get("firmware", {}).get("listen", {}).get("rounds", 0) * result.robots
        lines.append(f"completeness    min {result.completeness_min:.3f}, mean {result.completeness_mean:.3f}"
                     f" (records held of the swarm's {expected}, own included)")
        sync = "-" if result.sync_error_us is None else f"{result.sync_error_us} µs"
        lines.append(f"sync error      {sync} at most (sample 0's swarm stamp against its true time, "
                     f"{records} records)")
    if result.radio:
        radio = result.radio
        lines.append(f"radio           {radio['frames_sent']} frames sent, {radio['frames_delivered']} delivered, "
                     f"{radio['frames_collided']} collided, {radio['frames_lost']} lost, "
                     f"{radio['bytes_on_air']:,} B on air (channel busy {100 * radio['channel_busy_fraction']:.1f} %)")
    for report in result.robot_reports:
        if report["state"] == "fault":
            lines.append(f"robot {report['robot_id']}: fault {report['fault']} in phase {report['phase']}; "
                         "its last log lines:")
            lines.extend(f"    {text}" for text in report.get("last_log", []))
        if report["degraded"]:
            lines.append(f"robot {report['robot_id']}: degraded, going on without "
                         + ", ".join(f"{d} ({report['device_faults'][d]})" for d in report["degraded"]))
    for r in result.robot_results:
        if r.get("clipped_samples"):
            lines.append(f"robot {r['robot_id']}: {r['clipped_samples']} of {r['samples']} samples "
                         "clipped at the accelerometer's full scale (raise firmware.imu.accel_range)")
    return "\n".join(lines)
