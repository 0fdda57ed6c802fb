//! `hips servo`: bring-up and diagnosis of Dynamixel X-series servos on a protocol 2.0 bus
//! (scan, ping, read, write, torque, reboot), in words for people or as JSON. With
//! `--protocol feetech` the same commands talk to Feetech STS/SCS servos
//! ([`super::servo_feetech`]).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{anyhow, bail, Context};
use clap::{Args, Subcommand, ValueEnum};
use drivers::dynamixel::bus_time::{
    advice, sync_cycle, BusTiming, DRIVER_READ_LEN, DRIVER_WRITE_LEN,
};
use drivers::dynamixel::faults::describe_hardware_error;
use drivers::dynamixel::latency::latency_timer;
use drivers::dynamixel::model::model_name;
use drivers::dynamixel::registers::{self as reg, Register};
use drivers::dynamixel::{LinkOptions, ServoLink};
use serde_json::{json, Value};

use super::ids::parse_ids;

/// Talk to Dynamixel servos directly.
#[derive(Debug, Args)]
pub struct ServoArgs {
    #[command(subcommand)]
    command: ServoCommand,
}

/// The bus to use.
#[derive(Debug, Args)]
pub(super) struct BusArgs {
    /// Bus protocol: dynamixel (X-series, protocol 2.0) or feetech (STS/SCS, e.g. the SO-101).
    #[arg(long, default_value = "dynamixel")]
    pub(super) protocol: String,
    /// Serial port of the U2D2 (or a `hips mock-servo --link` path).
    #[arg(long, default_value = "/dev/ttyUSB0")]
    pub(super) port: PathBuf,
    /// Baud rate (bit/s). New servos ship at 57600.
    #[arg(long, default_value_t = 1_000_000)]
    pub(super) baud: u32,
    /// Reply timeout per attempt (ms).
    #[arg(long, default_value_t = 34)]
    pub(super) timeout_ms: u64,
    /// Extra attempts after a timeout or corrupted reply.
    #[arg(long, default_value_t = 2)]
    pub(super) retries: u32,
    /// Print JSON instead of text.
    #[arg(long)]
    pub(super) json: bool,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
pub(super) enum OnOff {
    On,
    Off,
}

#[derive(Debug, Subcommand)]
pub(super) enum ServoCommand {
    /// Find the servos on the bus, show their state and what control rate the bus allows.
    Scan {
        #[command(flatten)]
        bus: BusArgs,
        /// Ping these ids one by one (e.g. 1-20) instead of a broadcast ping.
        #[arg(long)]
        ids: Option<String>,
    },
    /// Ping servos: model and firmware.
    Ping {
        #[command(flatten)]
        bus: BusArgs,
        /// Servo ids, e.g. 1,2,3 or 1-4.
        #[arg(long)]
        ids: String,
    },
    /// Read a register by name (present_position) or address (132).
    Read {
        #[command(flatten)]
        bus: BusArgs,
        /// Servo ids.
        #[arg(long)]
        ids: String,
        /// Register name or decimal address; `list` prints the table.
        register: String,
    },
    /// Write a register (EEPROM registers, below address 64, need torque off).
    Write {
        #[command(flatten)]
        bus: BusArgs,
        /// Servo ids.
        #[arg(long)]
        ids: String,
        /// Register name or decimal address.
        register: String,
        /// Raw register value.
        #[arg(allow_negative_numbers = true)]
        value: i64,
        /// Write a goal_position outside the servo's own Min/Max Position Limit (52/48)
        /// anyway (the servo itself may still refuse it in position mode).
        #[arg(long)]
        force: bool,
    },
    /// Turn torque on or off.
    Torque {
        #[command(flatten)]
        bus: BusArgs,
        /// Servo ids.
        #[arg(long)]
        ids: String,
        /// on or off.
        state: OnOff,
    },
    /// Reboot servos (clears a hardware error once its cause is fixed).
    Reboot {
        #[command(flatten)]
        bus: BusArgs,
        /// Servo ids.
        #[arg(long)]
        ids: String,
    },
}

/// Run the command.
pub fn run(args: ServoArgs) -> anyhow::Result<()> {
    let protocol = match &args.command {
        ServoCommand::Scan { bus, .. }
        | ServoCommand::Ping { bus, .. }
        | ServoCommand::Read { bus, .. }
        | ServoCommand::Write { bus, .. }
        | ServoCommand::Torque { bus, .. }
        | ServoCommand::Reboot { bus, .. } => bus.protocol.clone(),
    };
    match protocol.as_str() {
        "dynamixel" => {}
        "feetech" => return super::servo_feetech::run(args.command),
        other => bail!("--protocol {other:?}: expected dynamixel or feetech"),
    }
    match args.command {
        ServoCommand::Scan { bus, ids } => scan(&bus, ids.as_deref()),
        ServoCommand::Ping { bus, ids } => ping(&bus, &ids),
        ServoCommand::Read { bus, ids, register } => read(&bus, &ids, &register),
        ServoCommand::Write {
            bus,
            ids,
            register,
            value,
            force,
        } => write(&bus, &ids, &register, value, force),
        ServoCommand::Torque { bus, ids, state } => write(
            &bus,
            &ids,
            reg::TORQUE_ENABLE.name,
            i64::from(matches!(state, OnOff::On)),
            false,
        ),
        ServoCommand::Reboot { bus, ids } => reboot(&bus, &ids),
    }
}

fn open(bus: &BusArgs) -> anyhow::Result<ServoLink> {
    let options = LinkOptions {
        response_timeout: Duration::from_millis(bus.timeout_ms),
        retries: bus.retries,
    };
    ServoLink::open(&bus.port, bus.baud, options)
        .with_context(|| format!("opening {} at {} bit/s", bus.port.display(), bus.baud))
}

fn register(name: &str) -> anyhow::Result<Register> {
    reg::lookup(name).ok_or_else(|| {
        anyhow!(drivers::DriverError::UnknownRegister {
            name: name.to_string()
        })
    })
}

pub(super) fn print(bus: &BusArgs, value: &Value, text: &str) {
    if bus.json {
        println!("{value}");
    } else {
        print!("{text}");
    }
}

/// State of one servo for scan.
fn servo_state(link: &mut ServoLink, id: u8) -> anyhow::Result<Value> {
    let mut get = |r: Register| -> anyhow::Result<i64> {
        Ok(reg::decode(&link.read(id, r.address, r.size, r.name)?.data))
    };
    let model = get(reg::MODEL_NUMBER)?;
    Ok(json!({
        "id": id,
        "model_number": model,
        "model": model_name(model as u16),
        "firmware": get(reg::FIRMWARE_VERSION)?,
        "baud_rate_register": get(reg::BAUD_RATE)?,
        "return_delay_us": get(reg::RETURN_DELAY_TIME)? * 2,
        "operating_mode": get(reg::OPERATING_MODE)?,
        "torque_enable": get(reg::TORQUE_ENABLE)?,
        "hardware_error_status": get(reg::HARDWARE_ERROR_STATUS)?,
        "hardware_error": describe_hardware_error(get(reg::HARDWARE_ERROR_STATUS)? as u8),
        "present_position": get(reg::PRESENT_POSITION)?,
        "input_voltage_v": get(reg::PRESENT_INPUT_VOLTAGE)? as f64 / 10.0,
        "temperature_degc": get(reg::PRESENT_TEMPERATURE)?,
    }))
}

fn scan(bus: &BusArgs, ids: Option<&str>) -> anyhow::Result<()> {
    let mut link = open(bus)?;
    let found: Vec<u8> = match ids {
        Some(list) => {
            let mut found = Vec::new();
            for id in parse_ids(list)? {
                match link.ping(id) {
                    Ok(_) => found.push(id),
                    Err(drivers::DriverError::NoReply { .. }) => {}
                    Err(e @ drivers::DriverError::BadReply { .. }) => eprintln!("warning: {e}"),
                    Err(e) => return Err(e.into()),
                }
            }
            found
        }
        None => link.scan()?.iter().map(|p| p.id).collect(),
    };
    let mut servos = Vec::new();
    for &id in &found {
        servos.push(servo_state(&mut link, id)?);
    }
    let latency = latency_timer(&bus.port);
    let max_delay_us = servos
        .iter()
        .filter_map(|s| s["return_delay_us"].as_i64())
        .max()
        .unwrap_or(0);
    let timing = BusTiming {
        baud: bus.baud,
        return_delay: Duration::from_micros(max_delay_us.max(0) as u64),
        latency_timer: latency.as_ref().map_or(Duration::ZERO, |l| l.value),
        ..BusTiming::tuned(bus.baud)
    };
    let lines = if found.is_empty() {
        Vec::new()
    } else {
        advice(&timing, found.len())
    };
    let cycle = sync_cycle(&timing, found.len(), DRIVER_READ_LEN, DRIVER_WRITE_LEN);
    let mut text = String::new();
    if found.is_empty() {
        text.push_str(&format!(
            "no servos answered on {} at {} bit/s; check power (the U2D2 does not power servos), \
             wiring, and try --baud 57600 (the factory setting)\n",
            bus.port.display(),
            bus.baud
        ));
    }
    for s in &servos {
        text.push_str(&format!(
            "id {:>3}  {:<12} fw {:<3} pos {:>6}  {:>4.1} V  {:>3} degC  torque {}  mode {}  return delay {} us  hw error: {}\n",
            s["id"], s["model"].as_str().unwrap_or("?"), s["firmware"], s["present_position"], s["input_voltage_v"].as_f64().unwrap_or(0.0),
            s["temperature_degc"], s["torque_enable"], s["operating_mode"], s["return_delay_us"], s["hardware_error"].as_str().unwrap_or("?")
        ));
    }
    match &latency {
        Some(l) => text.push_str(&format!(
            "USB latency timer: {} ms ({})\n",
            l.value.as_millis(),
            l.sysfs_path.display()
        )),
        None => text
            .push_str("USB latency timer: not a USB-serial port (or not readable); not counted\n"),
    }
    for l in &lines {
        text.push_str(&format!("advice: {l}\n"));
    }
    let value = json!({
        "port": bus.port.display().to_string(),
        "baud": bus.baud,
        "servos": servos,
        "latency_timer_ms": latency.as_ref().map(|l| l.value.as_millis() as u64),
        "sync_cycle_ms": cycle.cycle.as_secs_f64() * 1e3,
        "max_rate_hz": if found.is_empty() { Value::Null } else { json!(cycle.rate_hz) },
        "advice": lines,
    });
    print(bus, &value, &text);
    Ok(())
}

fn ping(bus: &BusArgs, ids: &str) -> anyhow::Result<()> {
    let mut link = open(bus)?;
    let mut out = Vec::new();
    let mut text = String::new();
    for id in parse_ids(ids)? {
        let p = link.ping(id)?;
        text.push_str(&format!(
            "id {id}: {} (model number {}), firmware {}{}\n",
            model_name(p.model_number),
            p.model_number,
            p.firmware,
            if p.alert {
                ", ALERT: hardware error (hips servo read hardware_error_status)"
            } else {
                ""
            }
        ));
        out.push(json!({"id": id, "model_number": p.model_number, "model": model_name(p.model_number), "firmware": p.firmware, "alert": p.alert}));
    }
    print(bus, &Value::Array(out), &text);
    Ok(())
}

fn read(bus: &BusArgs, ids: &str, name: &str) -> anyhow::Result<()> {
    if name == "list" {
        for r in reg::ALL {
            println!(
                "{:>3} {:<24} {} bytes {} {}",
                r.address,
                r.name,
                r.size,
                if r.writable { "rw" } else { "r " },
                r.unit
            );
        }
        return Ok(());
    }
    let r = register(name)?;
    let mut link = open(bus)?;
    let mut out = Vec::new();
    let mut text = String::new();
    for id in parse_ids(ids)? {
        let reply = link.read(id, r.address, r.size, r.name)?;
        let v = reg::decode(&reply.data);
        let extra = if r.name == reg::HARDWARE_ERROR_STATUS.name {
            format!(" ({})", describe_hardware_error(v as u8))
        } else {
            String::new()
        };
        text.push_str(&format!(
            "id {id}: {} ({}) = {v} {}{extra}\n",
            r.name, r.address, r.unit
        ));
        out.push(json!({"id": id, "register": r.name, "address": r.address, "value": v, "unit": r.unit, "alert": reply.alert}));
    }
    print(bus, &Value::Array(out), &text);
    Ok(())
}

fn write(bus: &BusArgs, ids: &str, name: &str, value: i64, force: bool) -> anyhow::Result<()> {
    let r = register(name)?;
    if !r.writable {
        bail!("{} ({}) is read-only", r.name, r.address);
    }
    let bytes = reg::encode(value, r.size)
        .ok_or_else(|| anyhow!("{value} does not fit in {} ({} bytes)", r.name, r.size))?;
    let mut link = open(bus)?;
    let ids = parse_ids(ids)?;
    if r.address == reg::GOAL_POSITION.address && !force {
        // A goal moves the servo: refuse one outside its own limits before anything is sent.
        for &id in &ids {
            let limit = |l: &mut drivers::dynamixel::ServoLink, x: reg::Register| {
                l.read(id, x.address, x.size, x.name)
                    .map(|rep| reg::decode(&rep.data))
            };
            let lo = limit(&mut link, reg::MIN_POSITION_LIMIT)?;
            let hi = limit(&mut link, reg::MAX_POSITION_LIMIT)?;
            if value < lo || value > hi {
                bail!(
                    "servo {id}: goal_position {value} is outside its position limits \
                     [{lo}, {hi}] (registers 52/48); nothing was written (--force to write it anyway)"
                );
            }
        }
    }
    let mut out = Vec::new();
    let mut text = String::new();
    for id in ids {
        link.write(id, r.address, &bytes, r.name).map_err(|e| {
            let hint = if r.address < 64 {
                " (EEPROM: turn torque off first: hips servo torque off)"
            } else {
                ""
            };
            anyhow!("{e}{hint}")
        })?;
        text.push_str(&format!("id {id}: {} ({}) <- {value}\n", r.name, r.address));
        out.push(json!({"id": id, "register": r.name, "address": r.address, "value": value}));
    }
    print(bus, &Value::Array(out), &text);
    Ok(())
}

fn reboot(bus: &BusArgs, ids: &str) -> anyhow::Result<()> {
    let mut link = open(bus)?;
    let mut out = Vec::new();
    let mut text = String::new();
    for id in parse_ids(ids)? {
        link.reboot(id)?;
        text.push_str(&format!("id {id}: rebooted\n"));
        out.push(json!({"id": id, "rebooted": true}));
    }
    print(bus, &Value::Array(out), &text);
    Ok(())
}
