//! A virtual chain of X-series servos speaking Protocol 2.0 on the far end
//! of a pseudo-terminal, so the real adapter ([`DynamixelDriver`]) runs
//! unchanged with no robot. Each motor has a control table, a simple model
//! (first-order position lag, a speed limit, the position limits) and
//! injectable faults: no reply, bad CRC, a hardware-error status, a stuck
//! shaft.
//!
//! [`DynamixelDriver`]: crate::dxl::DynamixelDriver

use crate::config::HardwareConfig;
use crate::driver::{angle, table, ticks};
use dynamixel2::checksum::calculate_checksum;
use dynamixel2::serial2::SerialPort;
use std::io;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Model number the virtual motors report (XM430-W350).
pub const VIRTUAL_MODEL: u16 = 1020;
/// Firmware version the virtual motors report.
pub const VIRTUAL_FIRMWARE: u8 = 52;
/// Time constant of the position lag [s].
pub const LAG: f64 = 0.03;
/// Shaft speed limit when no profile velocity is set [rad/s].
pub const MAX_SPEED: f64 = 8.0;

/// What goes wrong with a virtual motor.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// The motor stops replying (and ignores instructions).
    Silent,
    /// Replies carry a wrong CRC.
    BadCrc,
    /// The motor shuts down with a hardware error (overload): torque off,
    /// the alert bit in every reply, Hardware Error Status = 0x20.
    HardwareError,
    /// The shaft stops moving (blocked), replies stay normal.
    Stuck,
}

/// A fault of motor `id` from `at` seconds after the chain started.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    /// Kind.
    pub kind: FaultKind,
    /// Motor id.
    pub id: u8,
    /// Onset [s after start].
    pub at: f64,
}

impl Fault {
    /// Parse `KIND:ID@T` (`silent`, `crc`, `hwerror`, `stuck`), e.g. `silent:2@1.5`.
    pub fn parse(s: &str) -> Result<Fault, String> {
        let (kind, rest) = s
            .split_once(':')
            .ok_or_else(|| format!("fault {s:?}: expected KIND:ID@SECONDS"))?;
        let kind = match kind {
            "silent" => FaultKind::Silent,
            "crc" => FaultKind::BadCrc,
            "hwerror" => FaultKind::HardwareError,
            "stuck" => FaultKind::Stuck,
            k => {
                return Err(format!(
                    "fault {s:?}: unknown kind {k:?} (silent, crc, hwerror, stuck)"
                ))
            }
        };
        let (id, at) = rest.split_once('@').unwrap_or((rest, "0"));
        let id: u8 = id
            .parse()
            .map_err(|_| format!("fault {s:?}: motor id {id:?} is not a number 0 … 252"))?;
        let at: f64 = at
            .parse()
            .ok()
            .filter(|t: &f64| t.is_finite() && *t >= 0.0)
            .ok_or_else(|| format!("fault {s:?}: onset {at:?} is not a time ≥ 0 [s]"))?;
        Ok(Fault { kind, id, at })
    }
}

/// One virtual motor at start.
#[derive(Debug, Clone, PartialEq)]
pub struct VirtualMotorSpec {
    /// Bus id.
    pub id: u8,
    /// Shaft angle at start [rad].
    pub initial: f64,
    /// Position limits [rad].
    pub limits: (f64, f64),
}

impl VirtualMotorSpec {
    /// The motors of a `[hardware]` section, each starting a little off its
    /// straight pose (−0.02, 0, +0.02 rad in turn), as a real chain would
    /// after being switched on.
    pub fn from_config(hw: &HardwareConfig) -> Vec<VirtualMotorSpec> {
        hw.motors
            .iter()
            .enumerate()
            .map(|(i, m)| VirtualMotorSpec {
                id: m.id,
                initial: (m.zero_offset + 0.02 * ((i % 3) as f64 - 1.0))
                    .clamp(m.min_position, m.max_position),
                limits: (m.min_position, m.max_position),
            })
            .collect()
    }
}

/// What a virtual motor saw and where it is (for tests and the run summary).
#[derive(Debug, Clone, PartialEq)]
pub struct VirtualMotorReport {
    /// Bus id.
    pub id: u8,
    /// Goal positions received (sync or single writes).
    pub goal_writes: usize,
    /// Longest time between two goal writes [s] (`None`: fewer than two).
    pub max_goal_interval: Option<f64>,
    /// Torque enabled now.
    pub torque: bool,
    /// Torque was enabled at some time.
    pub torque_was_on: bool,
    /// Present shaft angle [rad].
    pub present: f64,
    /// Goal angle [rad].
    pub goal: f64,
}

struct Motor {
    id: u8,
    regs: [u8; 256],
    present: f64,
    goal_writes: usize,
    last_goal: Option<Instant>,
    max_interval: Option<f64>,
    torque_was_on: bool,
    hw_error_applied: bool,
}

impl Motor {
    fn u32_at(&self, a: u16) -> u32 {
        let a = a as usize;
        u32::from_le_bytes([
            self.regs[a],
            self.regs[a + 1],
            self.regs[a + 2],
            self.regs[a + 3],
        ])
    }
    fn set_u32(&mut self, a: u16, v: u32) {
        let a = a as usize;
        self.regs[a..a + 4].copy_from_slice(&v.to_le_bytes());
    }
    fn torque(&self) -> bool {
        self.regs[table::TORQUE_ENABLE as usize] != 0
    }
    /// Advance the model by `dt` seconds.
    fn advance(&mut self, dt: f64, stuck: bool) {
        if !self.torque() || stuck || dt <= 0.0 {
            return;
        }
        let goal = angle(self.u32_at(table::GOAL_POSITION) as i32);
        let pv = self.u32_at(table::PROFILE_VELOCITY) as f64 * 0.229 * std::f64::consts::TAU / 60.0;
        let vmax = if pv > 0.0 { pv } else { MAX_SPEED };
        let step = (goal - self.present) * (1.0 - (-dt / LAG).exp());
        self.present += step.clamp(-vmax * dt, vmax * dt);
    }
    fn report(&self) -> VirtualMotorReport {
        VirtualMotorReport {
            id: self.id,
            goal_writes: self.goal_writes,
            max_goal_interval: self.max_interval,
            torque: self.torque(),
            torque_was_on: self.torque_was_on,
            present: self.present,
            goal: angle(self.u32_at(table::GOAL_POSITION) as i32),
        }
    }
}

struct Chain {
    motors: Vec<Motor>,
    faults: Vec<Fault>,
    start: Instant,
    last: Instant,
}

impl Chain {
    fn active(&self, id: u8, kind: FaultKind) -> bool {
        let t = self.start.elapsed().as_secs_f64();
        self.faults
            .iter()
            .any(|f| f.id == id && f.kind == kind && t >= f.at)
    }

    fn advance(&mut self) {
        let now = Instant::now();
        let dt = (now - self.last).as_secs_f64();
        self.last = now;
        for i in 0..self.motors.len() {
            let id = self.motors[i].id;
            if self.active(id, FaultKind::HardwareError) && !self.motors[i].hw_error_applied {
                let m = &mut self.motors[i];
                m.hw_error_applied = true;
                m.regs[table::HARDWARE_ERROR_STATUS as usize] = 0x20;
                m.regs[table::TORQUE_ENABLE as usize] = 0;
            }
            let stuck = self.active(id, FaultKind::Stuck);
            self.motors[i].advance(dt, stuck);
            let p = ticks(self.motors[i].present) as u32;
            self.motors[i].set_u32(table::PRESENT_POSITION, p);
        }
    }

    /// Write `data` at `addr` of motor `i`; the error byte of the reply.
    fn write(&mut self, i: usize, addr: u16, data: &[u8]) -> u8 {
        let m = &mut self.motors[i];
        let a = addr as usize;
        if a + data.len() > 256 {
            return 0x04;
        }
        if addr == table::TORQUE_ENABLE && data.first() == Some(&1) && m.hw_error_applied {
            // A motor in shutdown refuses torque until rebooted.
            return 0x80;
        }
        if addr == table::GOAL_POSITION && data.len() == 4 {
            let g = i32::from_le_bytes([data[0], data[1], data[2], data[3]]);
            let lo = m.u32_at(table::MIN_POSITION_LIMIT) as i32;
            let hi = m.u32_at(table::MAX_POSITION_LIMIT) as i32;
            // X-series: a goal outside the limits is a data-limit error.
            if g < lo || g > hi {
                return 0x05;
            }
            let now = Instant::now();
            if let Some(prev) = m.last_goal {
                let dt = (now - prev).as_secs_f64();
                m.max_interval = Some(m.max_interval.map_or(dt, |x: f64| x.max(dt)));
            }
            m.last_goal = Some(now);
            m.goal_writes += 1;
        }
        if (addr == table::OPERATING_MODE || addr == table::MIN_POSITION_LIMIT) && m.torque() {
            // EEPROM area is locked while torque is on.
            return 0x07;
        }
        m.regs[a..a + data.len()].copy_from_slice(data);
        if m.torque() {
            m.torque_was_on = true;
        }
        0
    }

    fn error_byte(&self, i: usize) -> u8 {
        if self.motors[i].regs[table::HARDWARE_ERROR_STATUS as usize] != 0 {
            0x80
        } else {
            0
        }
    }
}

/// Byte-stuff a packet body: `FF FF FD` → `FF FF FD FD`.
fn stuff(body: &[u8], out: &mut Vec<u8>) {
    for &b in body {
        out.push(b);
        let n = out.len();
        if b == 0xFD && n >= 3 && out[n - 3] == 0xFF && out[n - 2] == 0xFF {
            // Only count stuffing inside the body (the header is not stuffed).
            out.push(0xFD);
        }
    }
}

fn unstuff(body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(body.len());
    let mut i = 0;
    while i < body.len() {
        out.push(body[i]);
        let n = out.len();
        if body[i] == 0xFD
            && n >= 3
            && out[n - 3] == 0xFF
            && out[n - 2] == 0xFF
            && body.get(i + 1) == Some(&0xFD)
        {
            i += 1;
        }
        i += 1;
    }
    out
}

/// A status packet from motor `id`.
fn status(id: u8, error: u8, params: &[u8], bad_crc: bool) -> Vec<u8> {
    let mut p = vec![0xFF, 0xFF, 0xFD, 0x00, id, 0, 0, 0x55, error];
    let start = p.len();
    stuff(params, &mut p);
    let len = (p.len() - start + 4) as u16;
    p[5..7].copy_from_slice(&len.to_le_bytes());
    let mut crc = calculate_checksum(0, &p);
    if bad_crc {
        crc ^= 0x5A5A;
    }
    p.extend_from_slice(&crc.to_le_bytes());
    p
}

/// Split one instruction packet off the front of `buf`: (id, instruction,
/// unstuffed parameters); bytes before a header and packets with a bad CRC
/// are dropped. `None`: no complete packet yet.
fn take_packet(buf: &mut Vec<u8>) -> Option<Option<(u8, u8, Vec<u8>)>> {
    let start = buf.windows(4).position(|w| w == [0xFF, 0xFF, 0xFD, 0x00]);
    let Some(start) = start else {
        let keep = buf.len().min(3);
        buf.drain(..buf.len() - keep);
        return None;
    };
    buf.drain(..start);
    if buf.len() < 8 {
        return None;
    }
    let len = u16::from_le_bytes([buf[5], buf[6]]) as usize;
    let total = 7 + len;
    if len < 3 {
        buf.drain(..4);
        return Some(None);
    }
    if buf.len() < total {
        return None;
    }
    let packet: Vec<u8> = buf.drain(..total).collect();
    let crc = u16::from_le_bytes([packet[total - 2], packet[total - 1]]);
    if crc != calculate_checksum(0, &packet[..total - 2]) {
        return Some(None);
    }
    Some(Some((packet[4], packet[7], unstuff(&packet[8..total - 2]))))
}

fn u16_at(p: &[u8], i: usize) -> Option<u16> {
    Some(u16::from_le_bytes([*p.get(i)?, *p.get(i + 1)?]))
}

impl Chain {
    fn index(&self, id: u8) -> Option<usize> {
        self.motors.iter().position(|m| m.id == id)
    }

    /// Replies to one instruction.
    fn handle(&mut self, id: u8, inst: u8, p: &[u8], out: &mut Vec<u8>) {
        self.advance();
        let reply = |c: &Chain, i: usize, err: u8, params: &[u8], out: &mut Vec<u8>| {
            let mid = c.motors[i].id;
            if c.active(mid, FaultKind::Silent) {
                return;
            }
            let bad = c.active(mid, FaultKind::BadCrc);
            out.extend(status(mid, err | c.error_byte(i), params, bad));
        };
        match inst {
            0x01 => {
                // Ping: one motor, or every motor for the broadcast id.
                let mut params = [0u8; 3];
                params[..2].copy_from_slice(&VIRTUAL_MODEL.to_le_bytes());
                params[2] = VIRTUAL_FIRMWARE;
                for i in 0..self.motors.len() {
                    if id == 0xFE || self.motors[i].id == id {
                        reply(self, i, 0, &params, out);
                    }
                }
            }
            0x02 => {
                let (Some(a), Some(n), Some(i)) = (u16_at(p, 0), u16_at(p, 2), self.index(id))
                else {
                    return;
                };
                let (a, n) = (a as usize, n as usize);
                if a + n > 256 {
                    reply(self, i, 0x04, &[], out);
                } else {
                    let data = self.motors[i].regs[a..a + n].to_vec();
                    reply(self, i, 0, &data, out);
                }
            }
            0x03 => {
                let (Some(a), Some(i)) = (u16_at(p, 0), self.index(id)) else {
                    return;
                };
                if self.active(id, FaultKind::Silent) {
                    return;
                }
                let e = self.write(i, a, &p[2..]);
                reply(self, i, e, &[], out);
            }
            0x82 => {
                // Sync read: replies in the order of the listed ids.
                let (Some(a), Some(n)) = (u16_at(p, 0), u16_at(p, 2)) else {
                    return;
                };
                let (a, n) = (a as usize, n as usize);
                for &mid in p.get(4..).unwrap_or(&[]) {
                    if let Some(i) = self.index(mid) {
                        if a + n <= 256 {
                            let data = self.motors[i].regs[a..a + n].to_vec();
                            reply(self, i, 0, &data, out);
                        }
                    }
                }
            }
            0x83 => {
                // Sync write: no reply.
                let (Some(a), Some(n)) = (u16_at(p, 0), u16_at(p, 2)) else {
                    return;
                };
                let n = n as usize;
                for chunk in p.get(4..).unwrap_or(&[]).chunks(n + 1) {
                    if chunk.len() == n + 1 {
                        if let Some(i) = self.index(chunk[0]) {
                            if !self.active(chunk[0], FaultKind::Silent) {
                                self.write(i, a, &chunk[1..]);
                            }
                        }
                    }
                }
            }
            _ => {
                if let Some(i) = self.index(id) {
                    reply(self, i, 0x02, &[], out);
                }
            }
        }
    }
}

/// A running virtual chain. Dropping it stops its thread.
pub struct VirtualChain {
    chain: Arc<Mutex<Chain>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

fn serve(mut port: SerialPort, chain: Arc<Mutex<Chain>>, stop: Arc<AtomicBool>) {
    let _ = port.set_read_timeout(Duration::from_millis(20));
    let mut buf: Vec<u8> = Vec::with_capacity(1024);
    let mut chunk = [0u8; 512];
    let mut out = Vec::with_capacity(1024);
    while !stop.load(Ordering::Relaxed) {
        match port.read(&mut chunk) {
            Ok(0) => continue,
            Ok(n) => buf.extend_from_slice(&chunk[..n]),
            Err(e)
                if e.kind() == io::ErrorKind::TimedOut || e.kind() == io::ErrorKind::WouldBlock =>
            {
                continue
            }
            Err(_) => {
                std::thread::sleep(Duration::from_millis(5));
                continue;
            }
        }
        while let Some(packet) = take_packet(&mut buf) {
            if let Some((id, inst, params)) = packet {
                out.clear();
                if let Ok(mut c) = chain.lock() {
                    c.handle(id, inst, &params, &mut out);
                }
                if !out.is_empty() {
                    let _ = port.write_all(&out);
                }
            }
        }
    }
}

impl VirtualChain {
    /// Start a chain of `motors` with `faults`; returns it and the host end
    /// of its pseudo-terminal (hand that to [`DynamixelDriver::new`]).
    ///
    /// [`DynamixelDriver::new`]: crate::dxl::DynamixelDriver::new
    pub fn start(
        motors: &[VirtualMotorSpec],
        faults: Vec<Fault>,
    ) -> io::Result<(VirtualChain, SerialPort)> {
        let (device, host) = SerialPort::pair()?;
        let now = Instant::now();
        let motors = motors
            .iter()
            .map(|s| {
                let mut m = Motor {
                    id: s.id,
                    regs: [0; 256],
                    present: s.initial,
                    goal_writes: 0,
                    last_goal: None,
                    max_interval: None,
                    torque_was_on: false,
                    hw_error_applied: false,
                };
                m.regs[0..2].copy_from_slice(&VIRTUAL_MODEL.to_le_bytes());
                m.regs[table::FIRMWARE_VERSION as usize] = VIRTUAL_FIRMWARE;
                m.regs[table::OPERATING_MODE as usize] = 3;
                m.set_u32(table::MIN_POSITION_LIMIT, ticks(s.limits.0) as u32);
                m.set_u32(table::MAX_POSITION_LIMIT, ticks(s.limits.1) as u32);
                m.set_u32(table::GOAL_POSITION, ticks(s.initial) as u32);
                m.set_u32(table::PRESENT_POSITION, ticks(s.initial) as u32);
                m
            })
            .collect();
        let chain = Arc::new(Mutex::new(Chain {
            motors,
            faults,
            start: now,
            last: now,
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (chain, stop) = (chain.clone(), stop.clone());
            std::thread::Builder::new()
                .name("virtual-dynamixel".into())
                .spawn(move || serve(device, chain, stop))?
        };
        Ok((
            VirtualChain {
                chain,
                stop,
                thread: Some(thread),
            },
            host,
        ))
    }

    /// Every motor's counters and state.
    pub fn report(&self) -> Vec<VirtualMotorReport> {
        match self.chain.lock() {
            Ok(mut c) => {
                c.advance();
                c.motors.iter().map(Motor::report).collect()
            }
            Err(_) => Vec::new(),
        }
    }
}

impl Drop for VirtualChain {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stuffing_round_trips() {
        let body = [1, 0xFF, 0xFF, 0xFD, 2, 0xFF, 0xFF, 0xFD, 0xFD];
        let mut s = Vec::new();
        stuff(&body, &mut s);
        assert_eq!(s.len(), body.len() + 2);
        assert_eq!(unstuff(&s), body);
    }

    #[test]
    fn fault_specs_parse_and_reject() {
        assert_eq!(
            Fault::parse("silent:2@1.5"),
            Ok(Fault {
                kind: FaultKind::Silent,
                id: 2,
                at: 1.5
            })
        );
        for bad in [
            "silent",
            "loud:1@0",
            "crc:x@1",
            "stuck:1@-1",
            "hwerror:300@1",
        ] {
            assert!(Fault::parse(bad).is_err(), "{bad}");
        }
    }
}
