//! What the emulator takes: [`EmulatorOptions`], its command line and a serde type in one, and
//! [`EmulatorConfig`], the options checked, with the seed drawn and the `[driver]` noise of the
//! configuration file ([`DriverNoise`]).

// The doc comments of the options are also their `--help` text, written for a terminal.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

use mti_config::{ConfigError, Section, check_range};
use mti_sim::{NoiseConfig, Profile};
use mti_xbus::{BaudCode, DeviceId};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use thiserror::Error;

/// The emulator's options: its command line (`mti-emulator --pty LINK …`, each field an
/// option of the same name in kebab case) and, with the same names and defaults, a serde type.
#[derive(Debug, Clone, PartialEq, clap::Args, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EmulatorOptions {
    /// The symlink to create for the slave tty (removed on exit).
    #[arg(long)]
    pub pty: PathBuf,
    /// Output rate at power-up, Hz (the driver sets its own).
    #[arg(long, default_value_t = EmulatorOptions::default().rate)]
    pub rate: u16,
    /// Motion of the simulated samples: static, drone or mixed.
    #[arg(long, default_value = "static")]
    pub profile: Profile,
    /// Line rate at power-up, Bd.
    #[arg(long, default_value_t = EmulatorOptions::default().baud)]
    pub baud: u32,
    /// Seed of the samples and fault draws (default: random, logged).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Device clock error, ppm (its 10 kHz clock runs this much fast).
    #[arg(long, default_value_t = EmulatorOptions::default().drift_ppm)]
    pub drift_ppm: f64,
    /// Probability that an MTData2 frame gets one byte changed, 0–1.
    #[arg(long, default_value_t = 0.0)]
    pub corrupt_rate: f64,
    /// Probability that an MTData2 frame is not sent, 0–1.
    #[arg(long, default_value_t = 0.0)]
    pub drop_rate: f64,
    /// Probability that an MTData2 frame has one byte deleted, 0–1.
    #[arg(long, default_value_t = 0.0)]
    pub drop_bytes_rate: f64,
    /// Probability that a false frame start (FA FF, a plausible MID, a length running into
    /// the real frame) is written before an MTData2 frame, 0–1.
    #[arg(long, default_value_t = 0.0)]
    pub false_preamble_rate: f64,
    /// Probability that 1..=--garbage-max random bytes are written before an MTData2
    /// frame, 0–1.
    #[arg(long, default_value_t = 0.0)]
    pub garbage_rate: f64,
    /// Most random bytes of one --garbage-rate flood, bytes.
    #[arg(long, default_value_t = EmulatorOptions::default().garbage_max)]
    pub garbage_max: usize,
    /// Write every MTData2 frame in two parts 0.2 ms apart, cut at an offset that cycles
    /// through 1..len-1 over successive frames.
    #[arg(long)]
    pub split_writes: bool,
    /// Deliver in bursts like a USB-serial converter with this latency timer, ms (0: off).
    #[arg(long, default_value_t = 0.0)]
    pub burst_ms: f64,
    /// With --burst-ms: bytes of a full USB packet, sent at once (62 as an FTDI chip; 0:
    /// timer only).
    #[arg(long, default_value_t = EmulatorOptions::default().usb_packet)]
    pub usb_packet: usize,
    /// The device id to answer ReqDID with, hex (several emulated devices side by side).
    #[arg(long, default_value_t = EmulatorOptions::default().device_id)]
    pub device_id: String,
    /// Unplug (close the pty, remove the link) this many seconds after the start.
    #[arg(long)]
    pub unplug_after: Option<f64>,
    /// Stay unplugged this many seconds, then link a new pty at the same path.
    #[arg(long, default_value_t = EmulatorOptions::default().unplug_for)]
    pub unplug_for: f64,
    /// After the first unplug, unplug again every this many seconds (each time for
    /// --unplug-for): an unplug/replug loop.
    #[arg(long, requires = "unplug_after")]
    pub unplug_every: Option<f64>,
    /// Log every MTData2 frame produced, once its fate is known (JSON lines: pc, stf, t_ns,
    /// the faults that hit it; docs/emulator.md, `mti_emulator::SentFrame`).
    #[arg(long)]
    pub log_sent: Option<PathBuf>,
    /// Write what the emulator did (frames, faults, unplugs, replugs, resets, lateness) to
    /// this file as one JSON object when it stops (`mti_emulator::EmulatorStats`).
    #[arg(long)]
    pub summary: Option<PathBuf>,
    /// Ignore this many GoToConfig while measuring (exercises the driver's Reset fallback).
    #[arg(long, default_value_t = 0)]
    pub ignore_goto_config: u32,
    /// PacketCounter at power-up.
    #[arg(long, default_value_t = 0)]
    pub counter_start: u16,
    /// SampleTimeFine at power-up, ticks (default: from the seed).
    #[arg(long)]
    pub stf_start: Option<u32>,
}

impl Default for EmulatorOptions {
    /// The defaults of the command line (no `--pty`: an empty path).
    fn default() -> Self {
        Self {
            pty: PathBuf::new(),
            rate: 100,
            profile: Profile::Static,
            baud: 115_200,
            seed: None,
            drift_ppm: 20.0,
            corrupt_rate: 0.0,
            drop_rate: 0.0,
            drop_bytes_rate: 0.0,
            false_preamble_rate: 0.0,
            garbage_rate: 0.0,
            garbage_max: 64,
            split_writes: false,
            burst_ms: 0.0,
            usb_packet: 62,
            device_id: "01600A3F".to_owned(),
            unplug_after: None,
            unplug_for: 3.0,
            unplug_every: None,
            log_sent: None,
            summary: None,
            ignore_goto_config: 0,
            counter_start: 0,
            stf_start: None,
        }
    }
}

impl EmulatorOptions {
    /// The command line that gives these options: `--pty=LINK` and every option whose value
    /// differs from its default as `--name=value`, named as the field in kebab case (so that
    /// a negative value is not taken for a flag; a set bool as a bare flag).
    /// `mti-emulator` parses it back to options equal to these.
    pub fn to_args(&self) -> Vec<String> {
        // a struct of numbers, strings and paths always serializes (paths as UTF-8 or lossy)
        let of = |o: &Self| serde_json::to_value(o).unwrap_or_default();
        let (this, defaults) = (of(self), of(&Self::default()));
        let mut args = vec![format!("--pty={}", self.pty.display())];
        for (key, value) in this.as_object().into_iter().flatten() {
            if key == "pty" || defaults.get(key) == Some(value) {
                continue;
            }
            let flag = format!("--{}", key.replace('_', "-"));
            match value {
                serde_json::Value::Bool(true) => args.push(flag),
                serde_json::Value::Bool(false) | serde_json::Value::Null => {}
                serde_json::Value::String(s) => args.push(format!("{flag}={s}")),
                other => args.push(format!("{flag}={other}")),
            }
        }
        args
    }
}

/// An option out of its range or in a combination the emulator cannot run.
#[derive(Debug, Error)]
pub enum OptionError {
    /// A value out of its range (the message names the option and the value).
    #[error(transparent)]
    Range(#[from] ConfigError),
    /// A value that is not one the option takes, or lacks a companion.
    #[error("{option}: {problem}")]
    Bad {
        /// The option and its value.
        option: String,
        /// What is wrong.
        problem: String,
    },
}

impl OptionError {
    fn bad(option: impl Into<String>, problem: impl Into<String>) -> Self {
        OptionError::Bad {
            option: option.into(),
            problem: problem.into(),
        }
    }
}

/// The part of `[driver]` the emulator uses: the simulator's error levels (`[driver.noise]`,
/// parsed strictly). The section's other keys are the driver's, which checks them.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(default)]
pub struct DriverNoise {
    /// The error levels of the simulated samples.
    pub noise: NoiseConfig,
}

impl Section for DriverNoise {
    const NAME: &'static str = "driver";
}

/// What the emulator runs with: the options, checked, and what they leave open.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorConfig {
    /// The options (every value in its range).
    pub options: EmulatorOptions,
    /// Seed of the simulator and of the fault draws (`--seed`, or drawn).
    pub seed: u64,
    /// The device id to answer with (`--device-id`, parsed).
    pub device_id: DeviceId,
    /// Error levels of the simulator (`[driver.noise]` of the configuration file).
    pub noise: NoiseConfig,
}

impl EmulatorConfig {
    /// Checks `options` and completes them with `noise` and the `seed` to use when
    /// `--seed` is not given.
    pub fn new(
        options: EmulatorOptions,
        noise: NoiseConfig,
        random_seed: u64,
    ) -> Result<Self, OptionError> {
        let a = &options;
        if a.pty.as_os_str().is_empty() {
            return Err(OptionError::bad("--pty", "the link path is empty"));
        }
        for (name, p) in [
            ("--corrupt-rate", a.corrupt_rate),
            ("--drop-rate", a.drop_rate),
            ("--drop-bytes-rate", a.drop_bytes_rate),
            ("--false-preamble-rate", a.false_preamble_rate),
            ("--garbage-rate", a.garbage_rate),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(OptionError::bad(
                    format!("{name} {p}"),
                    "must be between 0 and 1",
                ));
            }
        }
        check_range("command line", "--rate", a.rate, 1, 2000)?;
        check_range("command line", "--drift-ppm", a.drift_ppm, -1000.0, 1000.0)?;
        check_range("command line", "--burst-ms", a.burst_ms, 0.0, 1000.0)?;
        check_range("command line", "--unplug-for", a.unplug_for, 0.0, 1e6)?;
        if let Some(s) = a.unplug_after {
            check_range("command line", "--unplug-after", s, 0.0, 1e6)?;
        }
        check_range("command line", "--garbage-max", a.garbage_max, 1, 65_536)?;
        if let Some(s) = a.unplug_every {
            if a.unplug_after.is_none() {
                return Err(OptionError::bad(
                    format!("--unplug-every {s}"),
                    "needs --unplug-after",
                ));
            }
            check_range("command line", "--unplug-every", s, 0.0, 1e6)?;
            if s <= a.unplug_for {
                return Err(OptionError::bad(
                    format!("--unplug-every {s}"),
                    format!("must be longer than --unplug-for {}", a.unplug_for),
                ));
            }
        }
        if BaudCode::from_bps(a.baud).is_none() {
            return Err(OptionError::bad(
                format!("--baud {}", a.baud),
                "not a rate of the device",
            ));
        }
        let device_id = parse_device_id(&a.device_id).ok_or_else(|| {
            OptionError::bad(
                format!("--device-id {:?}", a.device_id),
                "not 1 to 8 hex digits",
            )
        })?;
        Ok(Self {
            seed: a.seed.unwrap_or(random_seed),
            device_id,
            noise,
            options,
        })
    }
}

/// A device id as the device prints it: 1–8 hex digits, optionally after `0x`.
fn parse_device_id(s: &str) -> Option<DeviceId> {
    let hex = s.trim();
    let hex = hex
        .strip_prefix("0x")
        .or_else(|| hex.strip_prefix("0X"))
        .unwrap_or(hex);
    if hex.is_empty() || hex.len() > 8 {
        return None;
    }
    u32::from_str_radix(hex, 16).ok().map(DeviceId)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        options: EmulatorOptions,
    }

    fn parse(args: &[&str]) -> Result<EmulatorOptions, clap::Error> {
        Cli::try_parse_from(std::iter::once("mti-emulator").chain(args.iter().copied()))
            .map(|c| c.options)
    }

    #[test]
    fn the_command_line_defaults_are_the_types_defaults() {
        let parsed = parse(&["--pty", "/tmp/x"]).unwrap();
        let want = EmulatorOptions {
            pty: "/tmp/x".into(),
            ..EmulatorOptions::default()
        };
        assert_eq!(parsed, want);
        // and so are serde's: a file naming only the link gives the same options
        let from_json: EmulatorOptions = serde_json::from_str(r#"{"pty": "/tmp/x"}"#).unwrap();
        assert_eq!(from_json, want);
        assert!(parse(&[]).is_err(), "--pty is required");
        let e = serde_json::from_str::<EmulatorOptions>(r#"{"pty": "/x", "drop": 1}"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("drop"), "{e}");
    }

    #[test]
    fn the_command_line_built_from_options_parses_back_to_them() {
        let o = EmulatorOptions {
            pty: "/tmp/a link".into(),
            rate: 400,
            profile: Profile::Drone,
            seed: Some(7),
            drift_ppm: -12.5,
            drop_rate: 0.001,
            split_writes: true,
            burst_ms: 16.0,
            device_id: "037003F2".to_owned(),
            unplug_after: Some(8.0),
            unplug_every: Some(20.0),
            log_sent: Some("/tmp/sent.jsonl".into()),
            stf_start: Some(u32::MAX),
            ..EmulatorOptions::default()
        };
        let args = o.to_args();
        assert!(args.contains(&"--split-writes".to_owned()), "{args:?}");
        assert!(
            !args.contains(&"--baud".to_owned()),
            "a default is left out: {args:?}"
        );
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        assert_eq!(parse(&refs).unwrap(), o);
        let plain = EmulatorOptions {
            pty: "/tmp/x".into(),
            ..EmulatorOptions::default()
        };
        assert_eq!(plain.to_args(), ["--pty=/tmp/x"]);
    }

    #[test]
    fn options_become_the_config_or_are_refused_by_name() {
        let o = parse(&[
            "--pty",
            "/tmp/x",
            "--rate",
            "400",
            "--device-id",
            "0x037003F2",
            "--drop-rate",
            "0.5",
            "--unplug-after",
            "1",
            "--unplug-every",
            "5",
        ])
        .unwrap();
        let c = EmulatorConfig::new(o.clone(), NoiseConfig::default(), 9).unwrap();
        assert_eq!(c.seed, 9);
        assert_eq!(c.device_id, DeviceId(0x0370_03F2));
        assert_eq!(c.options, o);
        let seeded = EmulatorOptions {
            seed: Some(4),
            ..o.clone()
        };
        assert_eq!(
            EmulatorConfig::new(seeded, NoiseConfig::default(), 9)
                .unwrap()
                .seed,
            4
        );
        let refused = |o: EmulatorOptions| {
            EmulatorConfig::new(o, NoiseConfig::default(), 0)
                .unwrap_err()
                .to_string()
        };
        let e = refused(EmulatorOptions {
            corrupt_rate: 2.0,
            ..o.clone()
        });
        assert!(e.contains("--corrupt-rate 2"), "{e}");
        let e = refused(EmulatorOptions {
            baud: 12_345,
            ..o.clone()
        });
        assert!(e.contains("--baud 12345"), "{e}");
        let e = refused(EmulatorOptions {
            unplug_every: Some(2.0),
            ..o.clone()
        });
        assert!(
            e.contains("--unplug-every 2") && e.contains("--unplug-for 3"),
            "{e}"
        );
        let e = refused(EmulatorOptions {
            device_id: "xyz".to_owned(),
            ..o.clone()
        });
        assert!(e.contains("--device-id \"xyz\""), "{e}");
        let e = refused(EmulatorOptions {
            drift_ppm: f64::NAN,
            ..o
        });
        assert!(e.contains("`--drift-ppm` = NaN"), "{e}");
    }
}
