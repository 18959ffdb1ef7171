//! [`TendonDriver`] for a chain of Dynamixel X-series servos over Protocol
//! 2.0, on the `dynamixel2` crate (packets, byte stuffing, CRC, sync
//! read/write on a `serial2` port).

use crate::config::HardwareConfig;
use crate::driver::{angle, table, ticks, BusError, BusFault, MotorInfo, TendonDriver};
use dynamixel2::instructions::SyncWriteData;
use dynamixel2::{Bus, InvalidMessage, ReadError, TransferError, WriteError};

/// A Dynamixel chain: the bus and the motors' ids in actuator order.
pub struct DynamixelDriver {
    bus: Bus<Vec<u8>, Vec<u8>>,
    ids: Vec<u8>,
    mode: u8,
    profile: (u32, u32),
    goals: Vec<SyncWriteData<u32>>,
}

fn read_fault(e: &ReadError) -> BusFault {
    match e {
        ReadError::Io(io) if io.kind() == std::io::ErrorKind::TimedOut => BusFault::Timeout,
        ReadError::Io(io) => BusFault::Io(io.to_string()),
        ReadError::InvalidMessage(InvalidMessage::InvalidChecksum(_)) => BusFault::Checksum,
        ReadError::InvalidMessage(m) => BusFault::BadReply(format!("{m:?}")),
        ReadError::MotorError(m) if m.alert() => BusFault::Alert(m.error_number()),
        ReadError::MotorError(m) => BusFault::Instruction(m.error_number()),
        ReadError::BufferFull(b) => BusFault::BadReply(b.to_string()),
    }
}

/// Runs one bus transaction, turning a panic inside `dynamixel2` into a
/// typed fault: its status-packet parser (0.9.1, `bus.rs`) subtracts 2
/// from the packet's LENGTH field unchecked, so a corrupted reply with
/// LENGTH 0 or 1 overflows (a panic in debug builds; in release a wrapped
/// length and an out-of-range slice). Unhandled, that would end the
/// process with torque on; as a fault it latches, and the loop switches
/// torque off.
fn guarded<T>(f: impl FnOnce() -> Result<T, BusError>) -> Result<T, BusError> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|_| {
        Err(BusError {
            motor: None,
            fault: BusFault::BadReply(
                "malformed status packet (the Protocol 2.0 parser failed on it)".into(),
            ),
        })
    })
}

fn write_fault(e: &WriteError) -> BusFault {
    BusFault::Io(e.to_string())
}

fn transfer_fault(e: &TransferError) -> BusFault {
    match e {
        TransferError::WriteError(w) => write_fault(w),
        TransferError::ReadError(r) => read_fault(r),
    }
}

impl DynamixelDriver {
    /// Open `device` at the configured baud rate.
    pub fn open(device: &str, hw: &HardwareConfig) -> Result<Self, BusError> {
        let port =
            dynamixel2::serial2::SerialPort::open(device, hw.baud).map_err(|e| BusError {
                motor: None,
                fault: BusFault::Io(format!("{device}: {e}")),
            })?;
        Self::new(port, hw)
    }

    /// A driver on an open serial port (a real adapter or the virtual chain's pty).
    pub fn new(
        port: dynamixel2::serial2::SerialPort,
        hw: &HardwareConfig,
    ) -> Result<Self, BusError> {
        let bus = Bus::with_buffers(port, vec![0; 1024], vec![0; 1024]).map_err(|e| BusError {
            motor: None,
            fault: BusFault::Io(e.to_string()),
        })?;
        let ids = hw.ids();
        Ok(DynamixelDriver {
            bus,
            goals: ids
                .iter()
                .map(|&motor_id| SyncWriteData { motor_id, data: 0 })
                .collect(),
            ids,
            mode: hw.operating_mode.register(),
            profile: (
                crate::driver::velocity_units(hw.profile_velocity),
                crate::driver::acceleration_units(hw.profile_acceleration),
            ),
        })
    }

    /// Every motor answering a broadcast ping (expected or not).
    pub fn scan(&mut self) -> Result<Vec<MotorInfo>, BusError> {
        let found = guarded(|| {
            self.bus.scan().map_err(|e| BusError {
                motor: None,
                fault: write_fault(&e),
            })
        })?;
        Ok(found
            .into_iter()
            .filter_map(|r| r.ok())
            .map(|r| MotorInfo {
                id: r.motor_id,
                model: r.data.model,
                firmware: r.data.firmware,
            })
            .collect())
    }

    /// `e`, or for a reply that rejected the instruction with the alert
    /// bit set, the motor's Hardware Error Status (what the alert is about:
    /// overload, overheating, …) where it can be read.
    fn with_alert(&mut self, e: BusError) -> BusError {
        match (e.motor, &e.fault) {
            (Some(id), BusFault::Alert(_)) => match self.hardware_error(id) {
                h @ BusError {
                    fault: BusFault::HardwareError(_),
                    ..
                } => h,
                _ => e,
            },
            _ => e,
        }
    }

    /// Read the Hardware Error Status of motor `id` (after an alert bit).
    fn hardware_error(&mut self, id: u8) -> BusError {
        let r = guarded(|| {
            self.bus
                .read_u8(id, table::HARDWARE_ERROR_STATUS)
                .map_err(|e| BusError::motor(id, transfer_fault(&e)))
        });
        match r {
            Ok(r) => BusError::motor(id, BusFault::HardwareError(r.data)),
            Err(e) => e,
        }
    }

    fn write_each(&mut self, address: u16, bytes: &[u8]) -> Result<(), BusError> {
        for i in 0..self.ids.len() {
            let id = self.ids[i];
            let r = guarded(|| {
                self.bus
                    .write(id, address, bytes)
                    .map_err(|e| BusError::motor(id, transfer_fault(&e)))
            });
            match r {
                Ok(r) if r.alert => return Err(self.hardware_error(id)),
                Ok(_) => {}
                Err(e) => return Err(self.with_alert(e)),
            }
        }
        Ok(())
    }
}

impl TendonDriver for DynamixelDriver {
    fn motor_count(&self) -> usize {
        self.ids.len()
    }

    fn ping(&mut self) -> Vec<(u8, Result<MotorInfo, BusError>)> {
        let ids = self.ids.clone();
        ids.into_iter()
            .map(|id| {
                let r = guarded(|| {
                    self.bus
                        .ping(id)
                        .map(|p| MotorInfo {
                            id,
                            model: p.data.model,
                            firmware: p.data.firmware,
                        })
                        .map_err(|e| BusError::motor(id, transfer_fault(&e)))
                })
                .map_err(|e| self.with_alert(e));
                (id, r)
            })
            .collect()
    }

    fn configure(&mut self) -> Result<(), BusError> {
        self.write_each(table::OPERATING_MODE, &[self.mode])?;
        let (v, a) = self.profile;
        self.write_each(table::PROFILE_ACCELERATION, &a.to_le_bytes())?;
        self.write_each(table::PROFILE_VELOCITY, &v.to_le_bytes())
    }

    fn set_torque(&mut self, on: bool) -> Result<(), BusError> {
        let mut first = None;
        for i in 0..self.ids.len() {
            let id = self.ids[i];
            let r = guarded(|| {
                self.bus
                    .write_u8(id, table::TORQUE_ENABLE, on as u8)
                    .map_err(|e| BusError::motor(id, transfer_fault(&e)))
            });
            let err = match r {
                Ok(r) if r.alert && on => Some(self.hardware_error(id)),
                Ok(_) => None,
                Err(e) if on => Some(self.with_alert(e)),
                Err(e) => Some(e),
            };
            if let Some(e) = err {
                if on {
                    return Err(e);
                }
                first.get_or_insert(e);
            }
        }
        first.map_or(Ok(()), Err)
    }

    fn write_goals(&mut self, angles: &[f64]) -> Result<(), BusError> {
        if angles.iter().any(|a| !a.is_finite()) {
            // (`ticks` would map NaN to tick 0: a jump to the shaft's zero.)
            return Err(BusError {
                motor: None,
                fault: BusFault::NonFiniteGoal,
            });
        }
        for (g, a) in self.goals.iter_mut().zip(angles) {
            g.data = ticks(*a) as u32;
        }
        guarded(|| {
            self.bus
                .sync_write_u32(table::GOAL_POSITION, &self.goals)
                .map_err(|e| BusError {
                    motor: None,
                    fault: write_fault(&e),
                })
        })
    }

    fn read_positions(&mut self, out: &mut [f64]) -> Result<(), BusError> {
        let mut first: Option<BusError> = None;
        let mut alert: Option<u8> = None;
        let mut i = 0;
        let ids = &self.ids;
        let bus = &mut self.bus;
        guarded(|| {
            bus.sync_read_u32_cb(ids, table::PRESENT_POSITION, |res| {
                let id = ids.get(i).copied().unwrap_or(0);
                match res {
                    Ok(resp) => {
                        if let Some(o) = out.get_mut(i) {
                            *o = angle(resp.data as i32);
                        }
                        if resp.alert && alert.is_none() {
                            alert = Some(id);
                        }
                    }
                    Err(e) => {
                        if first.is_none() {
                            first = Some(BusError::motor(id, read_fault(&e)));
                        }
                    }
                }
                i += 1;
            })
            .map_err(|e| BusError {
                motor: None,
                fault: write_fault(&e),
            })
        })?;
        if let Some(e) = first {
            return Err(self.with_alert(e));
        }
        if let Some(id) = alert {
            return Err(self.hardware_error(id));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A reply that rejects an instruction with the alert bit set is an
    /// `Alert` (the driver then reads the Hardware Error Status); before,
    /// it was reported as a plain rejection and the alert was lost.
    #[test]
    fn a_rejection_with_the_alert_bit_is_an_alert() {
        let fault = |raw| read_fault(&ReadError::MotorError(dynamixel2::MotorError { raw }));
        assert_eq!(fault(0x85), BusFault::Alert(5));
        assert_eq!(fault(0x05), BusFault::Instruction(5));
        assert!(BusFault::Alert(7).to_string().contains("alert bit"));
    }
}
