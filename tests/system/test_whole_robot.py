"""The whole robot: it owns its devices, runs its mission as phases, and spends CPU time.

The listen mission on the restructured firmware must give the band records of the firmware
before the restructuring, bit for bit, when no CPU time is charged (the reference records are
kept in tests/system/data); with CPU time the same records start later by exactly the time the
robot was busy. The processing of a record costs what the kernels' cost models say, in steps of
at most 2 ms, and a robot that computes still receives: a burst of packets during its
processing arrives whole through the interrupt path, and overflows the radio's FIFO when the
interrupt has to wait for the CPU.
"""

from __future__ import annotations

import json
from pathlib import Path


from host.binding import ffi, lib
from host.config import Config, FirmwareConfig, MissionConfig, updated
from host.mission.references import listen_result
from host.mission.setup import build_mission
from host.radio import Nrf24l01
from host.radio.base_station import Nrf24Driver, pack_message
from host.sim.kernel import PRIORITY_IRQ, Scheduler
from host.sim.swarm import Timing
from helpers.pipeline import processing_model_cycles

REFERENCE = json.loads((Path(__file__).parent / "data" / "listen_reference_records.json").read_text())


def _packed(record) -> bytes:
    buf = ffi.new("uint8_t[]", lib.BANDS_PACKED_MAX_BYTES)
    n = ffi.new("uint32_t *")
    assert lib.bands_record_pack(record, buf, lib.BANDS_PACKED_MAX_BYTES, n) == lib.FW_OK
    return bytes(ffi.buffer(buf, n[0]))


def _listen(cpu_time: bool, robots: int = 2, seed: int = 11, **fw):
    """The reference's listen: one record from the first instant the IMU is ready (100 ms),
    on exact clocks (the firmware before kept no swarm time)."""
    config = Config(mission=MissionConfig(robots=robots, seed=seed, cpu_time=cpu_time, clock_ppm=0),
                    firmware=updated(FirmwareConfig(mission="listen"), listen={"rounds": 1, "first_record_ms": 100},
                                     **fw))
    setup = build_mission(config, progress=False)
    for robot in setup.robots:
        robot.cpu.step_log = []
    setup.swarm.run(round(config.mission.duration_s * 1e6))
    return setup


def test_without_cpu_time_the_listen_records_are_the_ones_of_the_firmware_before():
    setup = _listen(cpu_time=False)
    for robot, expected in zip(setup.robots, REFERENCE["robots"]):
        report, record = robot.firmware.listen_result()
        assert (report.record_start_us, report.samples, report.mean_raw) == (
            expected["record_start_us"], expected["samples"], expected["mean_raw"])
        assert _packed(record).hex() == expected["packed_hex"]


def test_with_cpu_time_a_record_starts_later_by_the_time_the_robot_was_busy():
    """The record starts at the step after the one in which the IMU became ready (at the end
    of its 100 ms reset wait); that step's bus transfers (the MPU6050's configuration over
    400 kHz I2C) keep the robot busy, and the next step, which starts the FIFO, waits for it."""
    free = _listen(cpu_time=False).robots[0]
    setup = _listen(cpu_time=True)
    busy = setup.robots[0]
    start_free = free.firmware.listen_result()[0].record_start_us
    start_busy = busy.firmware.listen_result()[0].record_start_us
    boot_step = dict(busy.cpu.step_log)[start_free]  # busy time of the step at 100 ms
    assert start_free == 100_000
    assert start_busy == start_free + boot_step
    # The configuration is 8 register transfers at least: SMPLRT_DIV..ACCEL_CONFIG written and
    # read back (5 and 4 bytes), PWR_MGMT_1, INT_PIN_CFG, INT_ENABLE, USER_CTRL: > 0.5 ms.
    assert 500 < boot_step < 5_000


def test_a_tof_sensor_killed_mid_mission_leaves_the_robot_running_degraded():
    config = Config(mission=MissionConfig(robots=1, duration_s=3.0),
                    firmware=updated(FirmwareConfig(mission="listen"), mission="heartbeat"))
    setup = build_mission(config, progress=False)
    sensor = setup.devices[0].tof[1]

    def kill() -> None:
        sensor.faults.dead = True

    setup.scheduler.at(1_500_000, kill)
    setup.swarm.run(1_000_000)
    assert setup.robots[0].firmware.report().degraded == ()
    setup.swarm.run(3_000_000)
    report = setup.robots[0].firmware.report()
    assert report.state == "running"
    assert report.degraded == ("tof",)
    assert report.device_faults == {"tof": "FW_ERR_NACK"}
    log = [line.text for line in setup.devices[0].hardware.log]
    assert "robot 0: tof failed (-4), going on without it (degraded)" in log
    # The two others go on ranging.
    ranging = [s for s in setup.devices[0].tof if s.measurements > 0]
    assert len(ranging) == 3 and sensor.measurements < ranging[0].measurements


def test_a_listen_robot_whose_imu_dies_before_it_records_stops_in_its_fault_state():
    config = Config(mission=MissionConfig(robots=1, duration_s=2.0), firmware=FirmwareConfig(mission="listen"))
    setup = build_mission(config, progress=False)
    setup.devices[0].imu.faults.dead = True
    setup.swarm.run(2_000_000)
    report = setup.robots[0].firmware.report()
    assert (report.state, report.fault, report.phase) == ("fault", "FW_ERR_NACK", "imu_boot")
    log = [line.text for line in setup.devices[0].hardware.log]
    assert "robot 0: imu failed (-4), phase imu_boot needs it" in log


# ---- CPU time of the processing ----------------------------------------------------------

def _listen_run(robots: int = 2, seed: int = 11, **mission):
    """A listen mission of one round, run to its end: (setup, per robot its metrics.json
    result and record trace)."""
    config = Config(mission=MissionConfig(robots=robots, seed=seed, duration_s=25, **mission),
                    firmware=updated(FirmwareConfig(mission="listen"), listen={"rounds": 1}))
    setup = build_mission(config, progress=False)
    setup.swarm.run(round(config.mission.duration_s * 1e6))
    results = [listen_result(i, setup.positions[i], robot.firmware, setup.devices[i].imu,
                             config.firmware.imu.accel_range, setup.devices[i].hardware.robot_clock)
               for i, robot in enumerate(setup.robots)]
    return setup, results


def test_processing_s_is_the_modelled_time_of_mean_window_fft_and_bands():
    """processing_s (metrics.json) against the kernel table's figure for the robot's own
    record: the modelled cycles of mean removal, window, FFT and bands at 48 MHz, each job run
    alone in steps of WORK_STEP_KERNEL_CYCLES (tests/helpers/pipeline.py computes them with the
    host library; tests/kernels/test_target_steps.py checks they are the table's model column).

    The residue is small and has three parts, each bounded here: the robot chains the jobs
    (the step in which one ends begins the next with what is left of its budget, so slice
    boundaries, and the slices' fixed costs, differ from the table's: a few hundred cycles);
    each step's busy time is rounded up to a whole microsecond; processing_s is read on the
    robot's clock (30 ppm at most). Measured (seed 11): 68.060 ms against 68.034 ms modelled,
    41 steps."""
    setup, results = _listen_run()
    for robot, (result, trace) in zip(setup.robots, results):
        assert (result["samples"], result["nfft"]) == (5000, 8192)  # 15 s at 333.3 Hz
        model = processing_model_cycles(trace.samples, result["nfft"],
                                        round(result["sample_rate_hz"] * 1000))
        model_cycles = sum(cycles for cycles, _ in model.values())
        model_s = model_cycles / lib.WORK_CPU_HZ
        steps = sum(n for _, n in model.values()) + len(model)  # a job boundary may add one
        report = robot.firmware.report()
        # Only the kernels charge cycles: the robot's total is its one processing.
        assert abs(report.cycles - model_cycles) <= 0.001 * model_cycles
        residue_s = result["processing_s"] - report.cycles / lib.WORK_CPU_HZ
        assert 0 <= residue_s <= steps * 1e-6 + 30e-6 * model_s
        assert abs(result["processing_s"] - model_s) <= 0.002 * model_s + steps * 1e-6
        assert 0.060 < result["processing_s"] < 0.080  # about 68 ms: window + FFT + bands + mean


def test_a_listen_robot_charges_its_kernels_in_steps_of_at_most_two_milliseconds():
    setup, results = _listen_run(robots=1)
    report = setup.robots[0].firmware.report()
    assert 0 < report.longest_step_cycles <= lib.WORK_STEP_CYCLES_MAX
    # the budget is used, not wasted: the processing's steps are nearly full
    assert report.longest_step_cycles > 0.9 * lib.WORK_STEP_KERNEL_CYCLES
    steps = round(results[0][0]["processing_s"] * 1e6 / (lib.WORK_STEP_KERNEL_CYCLES / 48))
    assert report.cycles > (steps - 5) * 0.9 * lib.WORK_STEP_KERNEL_CYCLES
    # Bus time included: the IMU's FIFO is read one 72-byte burst (1.7 ms of I2C) per step.
    assert setup.robots[0].cpu.longest_step_us <= 2_000


def test_a_heartbeat_robot_charges_no_kernel_cycles():
    """The heartbeat mission runs no kernel: its steps charge no modelled cycles (only the wire
    time of their bus transfers keeps the robot busy, host side)."""
    config = Config(mission=MissionConfig(robots=1, duration_s=2.0),
                    firmware=updated(FirmwareConfig(mission="listen"), mission="heartbeat"))
    setup = build_mission(config, progress=False)
    setup.swarm.run(2_000_000)
    robot = setup.robots[0]
    report = robot.firmware.report()
    assert report.state == "running" and report.steps > 10
    assert (report.cycles, report.longest_step_cycles) == (0, 0)
    assert robot.cpu.busy_us > 0


# ---- simulated CPU time is real: a burst of packets during the processing ----------------

class PacketBurst:
    """A second transmitter on the medium: an nRF24L01 chip model operated by the base
    station's driver (by SPI commands, CE and its IRQ pin), sending `packets` as broadcasts
    one after the other (each starts when the previous one's TX_DS comes: 130 us settling plus
    the frame, about 470 us apart at 1 Mbps)."""

    def __init__(self, scheduler: Scheduler, medium, config: Config, packets: list[bytes]):
        self.s = scheduler
        self.chip = Nrf24l01(scheduler, medium, name="burst")
        rate = {0: 250_000, 1: 1_000_000, 2: 2_000_000}[config.radio.data_rate]
        self.driver = Nrf24Driver(self.chip, node_address=0x42, channel=config.radio.channel,
                                  data_rate_bps=rate)
        self.chip.connect_irq(lambda level: None if level else
                              self.s.at(self.s.now_us, self._on_irq, PRIORITY_IRQ))
        self.driver.init(scheduler.now_us)
        self.packets = list(packets)
        self.sent_us: list[int] = []

    def start(self) -> None:
        self._send()

    def _send(self) -> None:
        now = self.s.now_us
        self.sent_us.append(self.driver.send(now, 0xFF, self.packets[len(self.sent_us)], ack=False))

    def _on_irq(self) -> None:
        _, outcome = self.driver.service(self.s.now_us)
        if outcome is not None and len(self.sent_us) < len(self.packets):
            self._send()

    @property
    def end_us(self) -> int:
        return self.sent_us[-1] + 400 if len(self.sent_us) == len(self.packets) else lib.HAL_WAKE_NEVER


def _band_record_fragments(sender: int) -> list[bytes]:
    """Another robot's band record (the reference's first one) as the link cuts it: the
    fragments of one message."""
    bands = bytes.fromhex(REFERENCE["robots"][0]["packed_hex"])
    message = pack_message(lib.MSG_TYPE_BAND_RECORD, start_us=3_000_000, x_mm=100, y_mm=200,
                           record_seq=0, bands=bands)
    keep = ffi.new("uint8_t[]", message)
    tx = ffi.new("struct frag_tx *")
    assert lib.frag_tx_begin(tx, lib.MSG_TYPE_BAND_RECORD, sender, 9, 0, keep, len(message)) == lib.FW_OK
    out = []
    packet = ffi.new("uint8_t[32]")
    n = ffi.new("uint8_t *")
    for i in range(tx.count):
        assert lib.frag_tx_fragment(tx, i, packet, 32, n) == lib.FW_OK
        out.append(bytes(ffi.buffer(packet, n[0])))
    return out


def _burst_while_processing(irq_held: bool):
    """A listen robot (one round) and a burst of one band record's fragments that starts as
    the robot begins to process its record; the robot's report, link counters, interrupts
    and radio FIFO overflows just before the burst."""
    config = Config(mission=MissionConfig(robots=1, seed=5, duration_s=20.0, clock_ppm=0),
                    firmware=updated(FirmwareConfig(mission="listen"), listen={"rounds": 1}))
    setup = build_mission(config, progress=False)
    robot = setup.robots[0]
    robot.timing = Timing(cpu_time=True, irq_held_while_busy=irq_held)
    burst = PacketBurst(setup.scheduler, setup.medium, config, _band_record_fragments(sender=7))
    seen: dict[str, object] = {}

    def watch() -> None:
        # Processing has begun once the first kernel cycles are charged. (Not at the phase
        # change: the step that reads the record's last samples still holds the CPU for 10 ms
        # of I2C then, and a burst in that time overflows the RAM ring, which no step empties.)
        if robot.firmware.report().cycles > 0:
            seen["before"] = (robot.firmware.report(), robot.firmware.comms_report(),
                              robot.cpu.irqs, setup.devices[0].radio.stats.rx_fifo_overflows)
            burst.start()
            return
        setup.scheduler.at(setup.scheduler.now_us + 200, watch)

    setup.scheduler.at(17_500_000, watch)
    setup.swarm.run(round(config.mission.duration_s * 1e6))
    return setup, robot, burst, seen["before"]


def test_a_burst_during_processing_is_received_whole_through_the_interrupt_path():
    setup, robot, burst, (before, comms_before, irqs_before, overflows_before) = \
        _burst_while_processing(irq_held=False)
    listen, _ = robot.firmware.listen_result()
    count = len(burst.packets)
    assert count > 60  # a band record of 1981 bytes: more than 60 fragments, about 35 ms on air
    assert burst.end_us < listen.ready_us  # all of it came while the robot computed
    after = robot.firmware.report()
    radio = setup.devices[0].radio
    assert radio.stats.rx_fifo_overflows == overflows_before == 0
    assert after.radio_rx_ring_overflows == 0
    assert after.radio_rx_packets - before.radio_rx_packets >= count
    assert robot.cpu.irqs - irqs_before >= count  # each packet raised the line, served at once
    comms = robot.firmware.comms_report()
    assert comms.link.messages_received - comms_before.link.messages_received >= 1
    # The ISRs (SPI reads of the FIFO) preempted the kernels: the processing took longer than
    # its modelled cycles by their time (measured, seed 5: 71.3 ms against 68.0 ms).
    kernels_us = after.cycles * 1e6 / lib.WORK_CPU_HZ
    assert listen.ready_us - listen.record_end_us - kernels_us > 1_000


def test_the_same_burst_overflows_the_radio_fifo_when_the_interrupt_waits_for_the_cpu():
    """The same burst, with the robot's interrupt line held off while it computes (a main loop
    that masks interrupts over its kernels): a step keeps the CPU 1.67 ms, about 3.6 packets
    arrive meanwhile, and the nRF24L01's RX FIFO holds 3."""
    setup, robot, burst, (before, comms_before, irqs_before, overflows_before) = \
        _burst_while_processing(irq_held=True)
    count = len(burst.packets)
    radio = setup.devices[0].radio
    lost = radio.stats.rx_fifo_overflows - overflows_before
    after = robot.firmware.report()
    received = after.radio_rx_packets - before.radio_rx_packets
    assert robot.cpu.irqs_deferred > 0
    # How many are lost depends on where the burst's packets fall in the steps: 9 of 78 when
    # the burst started 2 ms later (before the record's polls followed its DATA_RDY edge), 3
    # now; the FIFO overflows either way.
    assert lost >= 2
    assert received == count - lost  # what the FIFO kept was drained once the CPU was free
    assert after.radio_rx_ring_overflows == 0  # the RAM ring was never the bottleneck
    comms = robot.firmware.comms_report()
    assert comms.link.messages_received == comms_before.link.messages_received  # not whole


def test_every_line_that_fired_before_a_step_is_served_by_it():
    """Interrupts arriving while the robot is busy are kept as pending lines until its next
    step (fw.h); a line that fires after another must not hide it. The radio's: the step after
    its interrupt reads the chip (the RX FIFO drained in the ISR, TX_DS and MAX_RT are the
    step's), one that had no radio interrupt does not. Driven by hand, between two of the
    kernel's steps, on a heartbeat robot whose radio idles in RX."""
    config = Config(mission=MissionConfig(robots=1, duration_s=3.0, clock_ppm=0, cpu_time=False),
                    firmware=updated(FirmwareConfig(mission="listen"), mission="heartbeat"))
    setup = build_mission(config, progress=False)
    setup.swarm.run(1_000_000)
    firmware, chip = setup.robots[0].firmware, setup.devices[0].radio
    t = setup.scheduler.now_us

    def radio_transfers_in_the_step(lines: list[int]) -> int:
        nonlocal t
        t += 1000
        for line in lines:
            firmware.irq(line, t)
        before = chip.stats.spi_transactions
        assert firmware.step(t).status == lib.FW_OK
        return chip.stats.spi_transactions - before

    others = [lib.HAL_IRQ_IMU, lib.HAL_IRQ_TOF0, lib.HAL_IRQ_TOF1, lib.HAL_IRQ_TOF2]
    for other in others:
        assert radio_transfers_in_the_step([other]) == 0, other  # no radio work of its own
        assert radio_transfers_in_the_step([lib.HAL_IRQ_RADIO, other]) > 0, other
        assert radio_transfers_in_the_step([other, lib.HAL_IRQ_RADIO]) > 0, other
    assert radio_transfers_in_the_step([lib.HAL_IRQ_RADIO, *others]) > 0
