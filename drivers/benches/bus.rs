//! One control cycle (sync write Goal Position + sync read Moving..Present Position) through
//! the real driver and the byte-level emulator on a pty, for 4 and 6 servos; next to it the
//! bus-time model's estimate for a real U2D2 bus at 1 Mbps.
//!
//! Run: `cargo bench -p drivers --bench bus`.

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use drivers::dynamixel::bus_time::{sync_cycle, BusTiming, DRIVER_READ_LEN, DRIVER_WRITE_LEN};
use drivers::dynamixel::{ArmConfig, DynamixelArm, JointConfig, LinkOptions, Model};
use mock_hw::servo_emu::{EmulatorConfig, ServoEmulator, ServoModel};

fn arm(n: u8) -> (ServoEmulator, DynamixelArm) {
    let ids: Vec<u8> = (1..=n).collect();
    let emu = ServoEmulator::start(EmulatorConfig::for_tests(ServoModel::Xm430W350, &ids))
        .expect("emulator");
    let joints = ids
        .iter()
        .map(|&id| JointConfig::new(&format!("j{id}"), id, Model::Xm430W350))
        .collect();
    let mut c = ArmConfig::new(emu.port(), joints);
    c.link = LinkOptions {
        response_timeout: Duration::from_millis(50),
        retries: 2,
    };
    let arm = DynamixelArm::connect(c).expect("connect");
    (emu, arm)
}

fn cycle(c: &mut Criterion) {
    let mut group = c.benchmark_group("sync_write_plus_sync_read");
    group
        .sample_size(30)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_millis(500));
    for n in [4u8, 6] {
        let model = sync_cycle(
            &BusTiming::tuned(1_000_000),
            usize::from(n),
            DRIVER_READ_LEN,
            DRIVER_WRITE_LEN,
        );
        let slow = BusTiming {
            latency_timer: Duration::from_millis(16),
            return_delay: Duration::from_micros(500),
            ..BusTiming::tuned(1_000_000)
        };
        let untuned = sync_cycle(&slow, usize::from(n), DRIVER_READ_LEN, DRIVER_WRITE_LEN);
        eprintln!(
            "model, {n} servos at 1 Mbps: tuned (latency 1 ms, return delay 0) {:.3} ms = {:.0} Hz; \
             factory (latency 16 ms, return delay 500 us) {:.3} ms = {:.0} Hz",
            model.cycle.as_secs_f64() * 1e3,
            model.rate_hz,
            untuned.cycle.as_secs_f64() * 1e3,
            untuned.rate_hz
        );
        let (_emu, mut arm) = arm(n);
        let goal = vec![0.1; usize::from(n)];
        group.bench_with_input(BenchmarkId::new("emulator_pty", n), &n, |b, _| {
            b.iter(|| {
                arm.command(&goal).expect("command");
                arm.read_state().expect("state")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, cycle);
criterion_main!(benches);
