//! `hips mock-servo --protocol feetech`: the Feetech emulator of `mock_hw::feetech_emu` served
//! on a pty in real time, for `hips servo --protocol feetech …`, the Feetech arm driver, or any
//! other client of the protocol (scservo_sdk, LeRobot).

use anyhow::{anyhow, Context};
use mock_hw::feetech_emu::{
    feetech_code_of_baud, FeetechEmulator, FeetechEmulatorConfig, FeetechModel,
};
use mock_hw::servo_emu::ClockMode;

use super::ids::parse_ids;
use super::mock_servo::{stalls, MockServoArgs};

/// Run the command for `--protocol feetech`.
pub fn run(args: MockServoArgs) -> anyhow::Result<()> {
    let ids = parse_ids(&args.ids)?;
    let name = args.model.as_deref().unwrap_or("sts3215");
    let model = FeetechModel::from_name(name).ok_or_else(|| {
        let names: Vec<&str> = FeetechModel::ALL.iter().map(|m| m.name()).collect();
        anyhow!(
            "unknown Feetech model {name:?}; known: {}",
            names.join(", ")
        )
    })?;
    let baud_code = feetech_code_of_baud(args.baud).ok_or_else(|| {
        anyhow!(
            "Feetech servos cannot run at {} bit/s (1000000, 500000, 250000, 128000, 115200, 76800, 57600, 38400)",
            args.baud
        )
    })?;
    if args.return_delay_us > 508 {
        anyhow::bail!("--return-delay-us {} is above 508", args.return_delay_us);
    }
    if !(args.backlash_deg.is_finite() && (0.0..=10.0).contains(&args.backlash_deg)) {
        anyhow::bail!("--backlash-deg {} is not in [0, 10]", args.backlash_deg);
    }
    let counts_per_deg = f64::from(model.max_count() + 1)
        / match model {
            FeetechModel::Sts3215 => 360.0,
            FeetechModel::Scs0009 => 300.0,
        };
    let config = FeetechEmulatorConfig {
        servos: ids.iter().map(|&id| (model, id)).collect(),
        baud_code,
        clock: ClockMode::RealTime,
        return_delay_code: (args.return_delay_us / 2) as u8,
        backlash_counts: args.backlash_deg * counts_per_deg,
        link: Some(args.link.clone()),
    };
    let stalled = stalls(&args.fault, &ids)?;
    let emu = FeetechEmulator::start(config).context("starting the Feetech emulator")?;
    for &id in &stalled {
        if let Some(s) = emu.bus().servo_mut(id) {
            let at = s.output();
            s.set_block(Some(at));
        }
        println!("fault: servo {id} is stalled (its shaft cannot move)");
    }
    let (tx, rx) = std::sync::mpsc::channel();
    ctrlc::set_handler(move || {
        let _ = tx.send(());
    })
    .context("installing the Ctrl-C handler")?;
    let id_list: Vec<String> = ids.iter().map(u8::to_string).collect();
    println!(
        "serving {} x {} (ids {}) at {} bit/s on {} -> {}; Ctrl-C to stop",
        ids.len(),
        model.name(),
        id_list.join(","),
        args.baud,
        args.link.display(),
        emu.pty_path().display()
    );
    println!(
        "try: hips servo scan --protocol feetech --port {} --baud {}",
        args.link.display(),
        args.baud
    );
    rx.recv().context("waiting for Ctrl-C")?;
    let stats = emu.bus().stats();
    emu.stop();
    println!(
        "stopped: {} packets, {} replies, {} with a bad checksum",
        stats.packets, stats.replies, stats.bad_checksum
    );
    Ok(())
}
