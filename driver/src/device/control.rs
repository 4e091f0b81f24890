//! The configuration handshake with an MTi-10: find the baud rate, get into the config state
//! (answering the power-up WakeUp, GoToConfig with retries, Reset as the fallback), read the
//! identity, apply the output configuration, optionally change the baud rate, and start the
//! measurement.

use super::output;
use super::{DeviceError, port};
use crate::xbus::{
    BaudCode, DeviceId, ErrorCode, FirmwareRev, FrameDecoder, Message, OutputSetting,
};
use mti_schemas::time::monotonic_ns;
use serialport::SerialPort;
use std::io::{ErrorKind, Read, Write};
use std::time::{Duration, Instant};

/// How long one GoToConfig waits for its ack.
const CONFIG_ACK_TIMEOUT: Duration = Duration::from_millis(300);
/// GoToConfig attempts before the Reset fallback.
const CONFIG_TRIES: u32 = 3;
/// How long a request waits for its reply.
const REPLY_TIMEOUT: Duration = Duration::from_millis(500);
/// How long to wait for the WakeUp after a Reset.
const WAKE_UP_TIMEOUT: Duration = Duration::from_secs(3);

/// What the driver asks of the device.
#[derive(Debug, Clone, PartialEq)]
pub struct SetupRequest {
    /// Baud rate (Bd) to run at: tried first, and set on the device if it answers at another
    /// rate; `None`: probe [`port::PROBE_BAUDS`] and keep the device's rate.
    pub baud: Option<u32>,
    /// The output configuration to apply.
    pub outputs: Vec<OutputSetting>,
    /// Only this device (its device id): another answering device is left measuring and
    /// refused with [`DeviceError::OtherDevice`]. `None`: whichever answers.
    pub device_id: Option<DeviceId>,
}

/// Who a device says it is.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceIdentity {
    /// The device id.
    pub device_id: DeviceId,
    /// The product code, e.g. `MTi-10-2A5G4`.
    pub product_code: String,
    /// The firmware revision.
    pub firmware: FirmwareRev,
    /// The line rate it answered at, Bd.
    pub baud: u32,
}

/// What the device said about itself and what it applied.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceInfo {
    /// The device id.
    pub device_id: DeviceId,
    /// The product code, e.g. `MTi-10-2A5G4`.
    pub product_code: String,
    /// The firmware revision.
    pub firmware: FirmwareRev,
    /// The line rate in use, Bd.
    pub baud: u32,
    /// The output configuration the device acknowledged.
    pub applied: Vec<OutputSetting>,
    /// The packet rate of `applied`, Hz.
    pub packet_rate_hz: u16,
}

/// An open port with its frame decoder.
pub struct Connection {
    port: Box<dyn SerialPort>,
    path: String,
    baud: u32,
    decoder: FrameDecoder,
    buf: Vec<u8>,
    last_read_ns: u64,
}

impl Connection {
    /// Opens `path` at `baud` (Bd).
    pub fn open(path: &str, baud: u32) -> Result<Self, DeviceError> {
        Ok(Self {
            port: port::open(path, baud)?,
            path: path.to_owned(),
            baud,
            decoder: FrameDecoder::new(),
            buf: vec![0; 4096],
            last_read_ns: 0,
        })
    }

    /// The port path.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The line rate, Bd.
    pub fn baud(&self) -> u32 {
        self.baud
    }

    /// The frame decoder holding what was read.
    pub fn decoder(&mut self) -> &mut FrameDecoder {
        &mut self.decoder
    }

    /// The decoder's counters.
    pub fn decoder_stats(&self) -> crate::xbus::DecoderStats {
        self.decoder.stats()
    }

    /// `CLOCK_MONOTONIC` ns right after the last read that returned bytes.
    pub fn last_read_ns(&self) -> u64 {
        self.last_read_ns
    }

    fn io(&self, what: &'static str, source: std::io::Error) -> DeviceError {
        DeviceError::Io {
            port: self.path.clone(),
            what,
            source,
        }
    }

    /// Sends one message.
    pub fn send(&mut self, msg: &Message) -> Result<(), DeviceError> {
        let frame = msg.to_frame()?;
        tracing::trace!(message = msg.name(), "sending");
        let r = self.port.write_all(&frame).and_then(|()| self.port.flush());
        r.map_err(|e| self.io("writing", e))
    }

    /// Reads what arrived (waiting up to [`port::READ_TIMEOUT`]) into the decoder; the number
    /// of bytes, 0 on timeout. A hang-up or I/O error means the device is gone.
    pub fn fill(&mut self) -> Result<usize, DeviceError> {
        match self.port.read(&mut self.buf) {
            Ok(0) => Err(self.io(
                "reading",
                std::io::Error::new(ErrorKind::UnexpectedEof, "end of file (hung up)"),
            )),
            Ok(n) => {
                self.last_read_ns = monotonic_ns();
                let bytes = self.buf.get(..n).unwrap_or_default();
                self.decoder.push(bytes);
                Ok(n)
            }
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::Interrupted) => Ok(0),
            Err(e) => Err(self.io("reading", e)),
        }
    }

    fn set_baud(&mut self, baud: u32) -> Result<(), DeviceError> {
        let r = self.port.set_baud_rate(baud);
        r.map_err(|source| DeviceError::Serial {
            port: self.path.clone(),
            source,
        })?;
        self.baud = baud;
        self.decoder.clear();
        let _ = self.port.clear(serialport::ClearBuffer::Input);
        Ok(())
    }

    /// Reads until a message `accept` takes arrives (returned), `timeout` passes (`None`), or
    /// the device sends an Error (an error naming `request`). A WakeUp is answered with
    /// WakeUpAck at once, so a device that just powered up stays in its config state.
    fn await_reply(
        &mut self,
        request: &'static str,
        timeout: Duration,
        mut accept: impl FnMut(&Message) -> bool,
    ) -> Result<Option<Message>, DeviceError> {
        let deadline = Instant::now() + timeout;
        loop {
            while let Some(frame) = self.decoder.next_frame() {
                let Ok(msg) = Message::from_frame(&frame) else {
                    continue;
                };
                match msg {
                    Message::WakeUp => {
                        tracing::debug!("WakeUp from the device; answering WakeUpAck");
                        self.send(&Message::WakeUpAck)?;
                        if accept(&Message::WakeUp) {
                            return Ok(Some(Message::WakeUp));
                        }
                    }
                    Message::Error { code, .. } => {
                        return Err(DeviceError::Device {
                            request,
                            code,
                            detail: String::new(),
                        });
                    }
                    m if accept(&m) => return Ok(Some(m)),
                    _ => {}
                }
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            self.fill()?;
        }
    }

    /// Sends `msg` and waits for the reply `accept` takes, trying `tries` times.
    fn request(
        &mut self,
        msg: &Message,
        tries: u32,
        accept: impl Fn(&Message) -> bool,
    ) -> Result<Message, DeviceError> {
        for _ in 0..tries {
            self.send(msg)?;
            if let Some(m) = self.await_reply(msg.name(), REPLY_TIMEOUT, &accept)? {
                return Ok(m);
            }
        }
        Err(DeviceError::Timeout {
            port: self.path.clone(),
            request: msg.name(),
            timeout_ms: REPLY_TIMEOUT.as_millis() as u64 * u64::from(tries),
        })
    }

    /// Sends GoToConfig up to [`CONFIG_TRIES`] times. `Ok(true)`: acknowledged; `Ok(false)`:
    /// no ack. Also reports (second value) whether any valid frame arrived meanwhile, i.e.
    /// whether the baud rate is right.
    fn try_go_to_config(&mut self) -> Result<(bool, bool), DeviceError> {
        let frames_before = self.decoder.stats().frames;
        for attempt in 1..=CONFIG_TRIES {
            self.send(&Message::GoToConfig)?;
            let ack = self.await_reply("GoToConfig", CONFIG_ACK_TIMEOUT, |m| {
                matches!(m, Message::GoToConfigAck)
            })?;
            if ack.is_some() {
                return Ok((true, true));
            }
            let heard = self.decoder.stats().frames > frames_before;
            if !heard {
                // Nothing valid at this rate: the baud rate is wrong (or nobody is there).
                return Ok((false, false));
            }
            tracing::debug!(attempt, "GoToConfig ignored while streaming; retrying");
        }
        Ok((false, true))
    }

    /// Resets the device and waits for its WakeUp (answered, so it stays in config).
    fn reset_and_wake(&mut self) -> Result<bool, DeviceError> {
        self.send(&Message::Reset)?;
        let woke = self.await_reply("Reset", WAKE_UP_TIMEOUT, |m| matches!(m, Message::WakeUp))?;
        Ok(woke.is_some())
    }

    /// Gets the device into its config state at the right baud rate: the rate the port was
    /// opened at first, then `baud`, then the usual rates.
    fn enter_config(&mut self, baud: Option<u32>) -> Result<(), DeviceError> {
        let mut bauds: Vec<u32> = vec![self.baud];
        for b in baud.into_iter().chain(port::PROBE_BAUDS) {
            if !bauds.contains(&b) {
                bauds.push(b);
            }
        }
        for &b in &bauds {
            if b != self.baud {
                self.set_baud(b)?;
            }
            let (acked, heard) = self.try_go_to_config()?;
            if acked {
                tracing::debug!(baud = b, "device in config state");
                return Ok(());
            }
            if heard {
                tracing::info!(
                    baud = b,
                    "the device ignores GoToConfig while streaming; resetting it"
                );
                if self.reset_and_wake()? {
                    let (acked, _) = self.try_go_to_config()?;
                    if acked {
                        return Ok(());
                    }
                }
                return Err(DeviceError::NoConfigState {
                    port: self.path.clone(),
                    tries: CONFIG_TRIES * 2,
                });
            }
        }
        Err(DeviceError::NoAnswer {
            port: self.path.clone(),
            tried: bauds
                .iter()
                .map(u32::to_string)
                .collect::<Vec<_>>()
                .join(", "),
        })
    }

    /// The whole handshake, ending in the measurement state; logs what the device is and
    /// what it applied.
    pub fn setup(&mut self, req: &SetupRequest) -> Result<DeviceInfo, DeviceError> {
        if req.outputs.is_empty() {
            return Err(DeviceError::NoOutputs);
        }
        let DeviceIdentity {
            device_id,
            product_code,
            firmware,
            ..
        } = self.enter_config_and_identify(req.baud)?;
        tracing::info!(
            port = %self.path,
            baud = self.baud,
            device_id = %device_id,
            product = %product_code,
            firmware = %firmware,
            kind = device_id.device_type().name(),
            "device found"
        );
        if let Some(want) = req.device_id
            && want != device_id
        {
            // Not ours: leave it measuring, as a driver of its own may expect it.
            let _ = self.request(&Message::GoToMeasurement, 1, |m| {
                matches!(m, Message::GoToMeasurementAck)
            });
            return Err(DeviceError::OtherDevice {
                port: self.path.clone(),
                found: device_id,
                wanted: want,
            });
        }
        if !device_id.is_mti10_series() {
            tracing::warn!(device_id = %device_id, "not an MTi-10 series device; trying anyway");
        }
        let applied = match self.request(
            &Message::SetOutputConfiguration(req.outputs.clone()),
            2,
            |m| matches!(m, Message::OutputConfiguration(_)),
        )? {
            Message::OutputConfiguration(a) => a,
            _ => Vec::new(),
        };
        tracing::info!(applied = %output::describe(&applied), "output configuration applied");
        if applied != req.outputs {
            tracing::warn!(
                requested = %output::describe(&req.outputs),
                applied = %output::describe(&applied),
                "the device changed the requested output configuration"
            );
        }
        if let Some(want) = req.baud
            && want != self.baud
        {
            self.change_baud(want)?;
        }
        self.go_to_measurement(&applied)?;
        let packet_rate_hz = output::packet_rate(&applied).unwrap_or(0);
        Ok(DeviceInfo {
            device_id,
            product_code,
            firmware,
            baud: self.baud,
            applied,
            packet_rate_hz,
        })
    }

    /// Asks the device who it is (answering a WakeUp, probing the baud rates with `baud`
    /// first) and leaves it measuring again; changes nothing of its configuration.
    pub fn identify(&mut self, baud: Option<u32>) -> Result<DeviceIdentity, DeviceError> {
        let id = self.enter_config_and_identify(baud)?;
        self.request(&Message::GoToMeasurement, 2, |m| {
            matches!(m, Message::GoToMeasurementAck)
        })?;
        Ok(id)
    }

    /// Answers a power-up WakeUp, gets the device into its config state and asks its device
    /// id, product code and firmware.
    fn enter_config_and_identify(
        &mut self,
        baud: Option<u32>,
    ) -> Result<DeviceIdentity, DeviceError> {
        // A device that just powered up sends WakeUp: answer it within 500 ms.
        self.await_reply("WakeUp", Duration::from_millis(50), |m| {
            matches!(m, Message::WakeUp)
        })?;
        self.enter_config(baud)?;
        let device_id =
            match self.request(&Message::ReqDid, 2, |m| matches!(m, Message::DeviceId(_)))? {
                Message::DeviceId(id) => id,
                _ => DeviceId(0),
            };
        let product_code = match self.request(&Message::ReqProductCode, 2, |m| {
            matches!(m, Message::ProductCode(_))
        })? {
            Message::ProductCode(p) => p,
            _ => String::new(),
        };
        let firmware = match self.request(&Message::ReqFwRev, 2, |m| {
            matches!(m, Message::FirmwareRev(_))
        })? {
            Message::FirmwareRev(f) => f,
            _ => FirmwareRev {
                major: 0,
                minor: 0,
                revision: 0,
                build: None,
            },
        };
        Ok(DeviceIdentity {
            device_id,
            product_code,
            firmware,
            baud: self.baud,
        })
    }

    fn change_baud(&mut self, want: u32) -> Result<(), DeviceError> {
        let code = BaudCode::from_bps(want).ok_or(DeviceError::UnsupportedBaud(want))?;
        tracing::info!(
            from = self.baud,
            to = want,
            "changing the device's baud rate"
        );
        self.request(&Message::SetBaudrate(code), 2, |m| {
            matches!(m, Message::BaudrateAck(_))
        })?;
        self.send(&Message::Reset)?;
        self.await_reply("Reset", REPLY_TIMEOUT, |m| matches!(m, Message::ResetAck))?;
        self.set_baud(want)?;
        let woke = self.await_reply("Reset", WAKE_UP_TIMEOUT, |m| matches!(m, Message::WakeUp))?;
        if woke.is_none() {
            return Err(DeviceError::Timeout {
                port: self.path.clone(),
                request: "Reset (WakeUp at the new baud rate)",
                timeout_ms: WAKE_UP_TIMEOUT.as_millis() as u64,
            });
        }
        Ok(())
    }

    fn go_to_measurement(&mut self, applied: &[OutputSetting]) -> Result<(), DeviceError> {
        let r = self.request(&Message::GoToMeasurement, 2, |m| {
            matches!(m, Message::GoToMeasurementAck)
        });
        match r {
            Err(DeviceError::Device { request, code, .. }) if code == ErrorCode::DATA_OVERFLOW => {
                let rate = output::packet_rate(applied).unwrap_or(0);
                Err(DeviceError::Device {
                    request,
                    code,
                    detail: format!(
                        "; the outputs need {} bytes per frame × {rate} Hz × 10 bits = {} Bd, \
                         the line runs at {} Bd",
                        output::frame_len(applied),
                        output::required_baud(applied),
                        self.baud
                    ),
                })
            }
            r => r.map(|_| ()),
        }
    }
}
