//! The host handshake against the emulator's device (issue 15, acceptance line 6): the
//! driver's sans-io [`Handshake`] and the emulator's sans-io [`Mti10`] talk over a simulated
//! line — every message encoded to its frame and decoded on the other side, nothing arrives
//! while the two ends run at different baud rates, a measuring device streams MTData2 at its
//! packet rate — on a simulated clock: no pty, no sleeping. Baud probing, GoToConfig retries,
//! the Reset fallback, WakeUp, the baud-rate change and the device's refusals are each run.
//! (The test sits in the tests crate: the driver does not depend on the emulator.)

use mti_driver::device::handshake::{
    CONFIG_TRIES, Command, FIRST_WAKE_UP_NS, Finished, Goal, Handshake, PROBE_BAUDS,
};
use mti_driver::device::{DeviceError, SetupRequest, output};
use mti_driver::xbus::{ErrorCode, FrameDecoder, Message, MtData2, Precision};
use mti_emulator::mti10::{self, Action, Mti10, State};
use std::collections::VecDeque;

/// Virtual time the device runs alone before the host starts, ns.
const DEVICE_HEAD_START_NS: u64 = 2_000_000_000;
/// Virtual time after which a run is stuck, ns.
const GIVE_UP_NS: u64 = 120_000_000_000;

/// One message on its way, encoded as its frame, and the line rate it was sent at.
struct InFlight {
    frame: Vec<u8>,
    baud: u32,
    to_device: bool,
}

/// The host, the device and the line between them.
struct Line {
    host: Handshake,
    dev: Mti10,
    now: u64,
    host_baud: u32,
    queue: VecDeque<InFlight>,
    next_sample: Option<u64>,
    /// Every message the host sent, in order.
    host_sent: Vec<Message>,
    /// Every message the device sent, in order (MTData2 not included).
    dev_sent: Vec<Message>,
    /// Resets the device went through.
    reboots: u32,
    host_decoder: FrameDecoder,
    dev_decoder: FrameDecoder,
}

impl Line {
    /// A device booting at time 0 at `dev_baud` with `rate_hz`, run alone until the host
    /// starts with `goal` on a port opened at `host_baud`.
    fn new(dev: Mti10, goal: Goal, host_baud: u32) -> Self {
        let mut line = Self {
            host: Handshake::new(goal, "/dev/sim", host_baud),
            dev,
            now: 0,
            host_baud,
            queue: VecDeque::new(),
            next_sample: None,
            host_sent: Vec::new(),
            dev_sent: Vec::new(),
            reboots: 0,
            host_decoder: FrameDecoder::new(),
            dev_decoder: FrameDecoder::new(),
        };
        // the device alone: it boots, sends WakeUp into the void, and starts measuring
        while line.now < DEVICE_HEAD_START_NS {
            let actions = line.dev.tick(line.now);
            line.device_did(actions);
            line.queue.clear();
            let next = [line.dev.next_timer(), Some(DEVICE_HEAD_START_NS)]
                .into_iter()
                .flatten()
                .filter(|&t| t > line.now)
                .min()
                .unwrap_or(DEVICE_HEAD_START_NS);
            line.now = next;
        }
        line.next_sample = (line.dev.state == State::Measurement).then_some(line.now);
        line
    }

    fn device_did(&mut self, actions: Vec<Action>) {
        for a in actions {
            match a {
                Action::Send(m) => {
                    self.dev_sent.push(m.clone());
                    self.put(&m, self.dev.baud, false);
                }
                Action::Reboot => {
                    self.reboots += 1;
                    self.next_sample = None;
                }
                Action::StartMeasuring => {
                    self.next_sample = Some(self.now + self.period_ns());
                }
            }
        }
        if self.dev.state != State::Measurement {
            self.next_sample = None;
        }
    }

    fn host_did(&mut self, commands: Vec<Command>) {
        for c in commands {
            match c {
                Command::Send(m) => {
                    self.host_sent.push(m.clone());
                    self.put(&m, self.host_baud, true);
                }
                Command::SetBaud(b) => {
                    self.host_baud = b;
                    self.host_decoder.clear();
                }
            }
        }
    }

    fn put(&mut self, m: &Message, baud: u32, to_device: bool) {
        let frame = m.to_frame().expect("a message of the handshake encodes");
        self.queue.push_back(InFlight {
            frame,
            baud,
            to_device,
        });
    }

    fn period_ns(&self) -> u64 {
        1_000_000_000 / u64::from(self.dev.packet_rate().unwrap_or(100).max(1))
    }

    /// Delivers what is on the line (what was sent at the receiver's rate arrives).
    fn deliver(&mut self) {
        while let Some(f) = self.queue.pop_front() {
            if f.to_device {
                if f.baud != self.dev.baud || matches!(self.dev.state, State::Booting { .. }) {
                    continue;
                }
                self.dev_decoder.push(&f.frame);
                while let Some(frame) = self.dev_decoder.next_frame() {
                    let msg = Message::from_frame(&frame).ok();
                    let actions = self.dev.handle(msg, self.now);
                    self.device_did(actions);
                }
            } else {
                if f.baud != self.host_baud {
                    continue;
                }
                self.host_decoder.push(&f.frame);
                while let Some(frame) = self.host_decoder.next_frame() {
                    let msg = Message::from_frame(&frame).ok();
                    let commands = self.host.on_frame(msg, self.now);
                    self.host_did(commands);
                }
            }
        }
    }

    /// Runs until the host's handshake is over; its result.
    fn run(&mut self) -> Result<Finished, DeviceError> {
        let start = self.host.start(self.now);
        self.host_did(start);
        loop {
            self.deliver();
            if let Some(r) = self.host.take_outcome() {
                return r;
            }
            assert!(self.now < GIVE_UP_NS, "stuck at {} ns", self.now);
            let next = [
                self.host.deadline(),
                self.dev.next_timer(),
                self.next_sample,
            ]
            .into_iter()
            .flatten()
            .min()
            .expect("something is due");
            self.now = next.max(self.now);
            if self.next_sample.is_some_and(|t| t <= self.now) {
                let sample = Message::MtData2(MtData2 {
                    packet_counter: Some(1),
                    ..MtData2::default()
                });
                self.put(&sample, self.dev.baud, false);
                self.next_sample = Some(self.now + self.period_ns());
            }
            let actions = self.dev.tick(self.now);
            self.device_did(actions);
            let commands = self.host.tick(self.now);
            self.host_did(commands);
        }
    }

    fn host_sent(&self, m: &Message) -> usize {
        self.host_sent.iter().filter(|x| *x == m).count()
    }
}

fn request(rate: u16, baud: Option<u32>) -> SetupRequest {
    SetupRequest {
        baud,
        outputs: output::build(rate, &output::Output::ALL, Precision::Float32),
        device_id: None,
    }
}

fn setup_info(r: Result<Finished, DeviceError>) -> mti_driver::device::DeviceInfo {
    match r {
        Ok(Finished::Setup(info)) => info,
        other => panic!("not a finished setup: {other:?}"),
    }
}

#[test]
fn a_device_that_just_powered_up_is_answered_and_set_up() {
    // the host starts while the device's WakeUp window is open
    let mut dev = Mti10::new(100, 115_200, 0);
    dev.tick(0);
    let mut line = Line {
        host: Handshake::new(Goal::Setup(request(100, None)), "/dev/sim", 115_200),
        dev,
        now: 1,
        host_baud: 115_200,
        queue: VecDeque::new(),
        next_sample: None,
        host_sent: Vec::new(),
        dev_sent: vec![Message::WakeUp],
        reboots: 0,
        host_decoder: FrameDecoder::new(),
        dev_decoder: FrameDecoder::new(),
    };
    line.put(&Message::WakeUp, 115_200, false);
    let info = setup_info(line.run());
    assert_eq!(line.host_sent.first(), Some(&Message::WakeUpAck));
    assert_eq!(line.dev.state, State::Measurement);
    assert_eq!(info.device_id, mti10::DEVICE_ID);
    assert_eq!(info.product_code, mti10::PRODUCT_CODE);
    assert_eq!(info.firmware, mti10::FIRMWARE);
    assert_eq!(info.baud, 115_200);
    assert_eq!(info.applied, mti10::clamp(&request(100, None).outputs));
    assert_eq!(info.applied, line.dev.outputs);
    assert_eq!(info.packet_rate_hz, 100);
    assert_eq!(line.reboots, 0);
    // answered within the device's 500 ms window: it never started measuring by itself
    assert!(line.now < mti10::WAKE_UP_WINDOW_NS, "took {} ns", line.now);
}

#[test]
fn the_baud_rate_is_probed_and_a_device_ignoring_go_to_config_is_reset() {
    let mut dev = Mti10::new(100, 460_800, 0);
    dev.ignore_goto_config = 10;
    let mut line = Line::new(dev, Goal::Setup(request(100, None)), 115_200);
    assert_eq!(line.dev.state, State::Measurement);
    let info = setup_info(line.run());
    assert_eq!(info.baud, 460_800);
    assert_eq!(line.dev.baud, 460_800);
    assert_eq!(line.dev.state, State::Measurement);
    assert_eq!(line.reboots, 1, "one Reset");
    // at 460800 Bd: CONFIG_TRIES GoToConfig ignored while streaming, then Reset, WakeUpAck
    // and one GoToConfig acknowledged
    let from_reset: Vec<&Message> = line
        .host_sent
        .iter()
        .skip_while(|m| **m != Message::Reset)
        .take(3)
        .collect();
    assert_eq!(
        from_reset,
        [&Message::Reset, &Message::WakeUpAck, &Message::GoToConfig]
    );
    let before = PROBE_BAUDS.iter().position(|&b| b == 460_800).unwrap();
    // one GoToConfig at each silent rate before, CONFIG_TRIES at the right one, one after
    let expected = before as u32 + CONFIG_TRIES + 1;
    assert_eq!(line.host_sent(&Message::GoToConfig), expected as usize);
    assert_eq!(line.dev.ignore_goto_config, 10 - CONFIG_TRIES);
}

#[test]
fn the_baud_rate_is_changed_with_a_reset_and_the_wake_up_at_the_new_rate() {
    let dev = Mti10::new(100, 115_200, 0);
    let mut line = Line::new(dev, Goal::Setup(request(400, Some(921_600))), 115_200);
    let info = setup_info(line.run());
    assert_eq!(info.baud, 921_600);
    assert_eq!(line.dev.baud, 921_600);
    assert_eq!(line.dev.state, State::Measurement);
    assert_eq!(line.reboots, 1);
    assert_eq!(line.host_baud, 921_600);
    assert_eq!(
        line.host_sent(&Message::SetBaudrate(
            mti_driver::xbus::BaudCode::from_bps(921_600).unwrap()
        )),
        1
    );
    assert!(line.dev_sent.contains(&Message::BaudrateAck(None)));
}

#[test]
fn a_silent_line_is_reported_with_every_rate_tried() {
    // a device at a rate the host does not probe
    let dev = Mti10::new(100, 38_400, 0);
    let mut line = Line::new(dev, Goal::Setup(request(100, None)), 115_200);
    let state_before = line.dev.state;
    match line.run() {
        Err(DeviceError::NoAnswer { port, tried }) => {
            assert_eq!(port, "/dev/sim");
            let want: Vec<String> = PROBE_BAUDS.iter().map(u32::to_string).collect();
            assert_eq!(tried, want.join(", "));
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(line.host_sent(&Message::GoToConfig), PROBE_BAUDS.len());
    assert_eq!(line.dev.state, state_before, "left as it was");
}

#[test]
fn another_device_is_left_measuring_and_refused() {
    let mut dev = Mti10::new(100, 115_200, 0);
    dev.device_id = mti_driver::xbus::DeviceId(0x0160_0B00);
    let mut req = request(100, None);
    req.device_id = Some(mti10::DEVICE_ID);
    let mut line = Line::new(dev, Goal::Setup(req), 115_200);
    match line.run() {
        Err(DeviceError::OtherDevice { found, wanted, .. }) => {
            assert_eq!(found.0, 0x0160_0B00);
            assert_eq!(wanted, mti10::DEVICE_ID);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(line.dev.state, State::Measurement);
    assert_eq!(line.host_sent.last(), Some(&Message::GoToMeasurement));
    assert!(
        !line
            .host_sent
            .iter()
            .any(|m| matches!(m, Message::SetOutputConfiguration(_))),
        "nothing of its configuration changed"
    );
}

#[test]
fn outputs_the_line_cannot_carry_are_refused_with_the_arithmetic() {
    let dev = Mti10::new(100, 115_200, 0);
    let mut req = request(1000, None);
    req.outputs = output::build(1000, &output::Output::ALL, Precision::Float64);
    let mut line = Line::new(dev, Goal::Setup(req), 115_200);
    match line.run() {
        Err(DeviceError::Device {
            request,
            code,
            detail,
        }) => {
            assert_eq!(request, "GoToMeasurement");
            assert_eq!(code, ErrorCode::DATA_OVERFLOW);
            assert!(detail.contains("the line runs at 115200 Bd"), "{detail}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(line.dev.state, State::Config);
}

#[test]
fn identify_asks_and_leaves_the_configuration_alone() {
    let dev = Mti10::new(100, 921_600, 0);
    let outputs_before = dev.outputs.clone();
    let mut line = Line::new(dev, Goal::Identify(Some(921_600)), 115_200);
    match line.run() {
        Ok(Finished::Identify(id)) => {
            assert_eq!(id.device_id, mti10::DEVICE_ID);
            assert_eq!(id.baud, 921_600);
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(line.dev.outputs, outputs_before);
    assert_eq!(line.dev.state, State::Measurement);
    // the requested rate is probed right after the port's own: two GoToConfig in all
    assert_eq!(line.host_sent(&Message::GoToConfig), 2);
    assert_eq!(line.host_baud, 921_600);
    // the host waited for a power-up WakeUp first, then probed
    assert!(line.now > DEVICE_HEAD_START_NS + FIRST_WAKE_UP_NS);
}
