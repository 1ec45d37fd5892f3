//! The messages that cross process boundaries, as `#[repr(C)]` structs in shared memory.
//!
//! Each has a stable iceoryx2 type name (part of the service identity) and a C layout
//! documented field by field, so a reader in another language (iceoryx2's Python bindings
//! and ctypes) can open our services. All fields are 8-byte aligned scalars or byte arrays;
//! there are no pointers and no padding holes besides the explicit `_reserved` fields.
//!
//! Shared memory is validated like network input: [`Measurement::validate`] and
//! [`Command::validate`] are what receivers call before trusting a message.

use iceoryx2::prelude::ZeroCopySend;

use crate::name::ControllerName;

/// Flag bits carried in [`PlantState::flags`] and copied into [`Measurement::flags`].
pub mod flags {
    /// The robot has fallen (|pitch| ≥ π/2); the plant applies no torque any more.
    pub const FALLEN: u32 = 1 << 0;
    /// The last tick of the run: receivers reply as usual, then shut down.
    pub const FINAL: u32 = 1 << 1;
    /// The plant was reset since the previous tick: controllers clear their internal state.
    pub const RESET: u32 = 1 << 2;
    /// An impulse was applied at the start of this tick.
    pub const PUSHED: u32 = 1 << 3;
    /// The plant ticks against the wall clock (realtime mode): it waits for the active
    /// controller alone, so a shadow controller may poll at its own pace instead of being
    /// woken for every measurement.
    pub const REALTIME: u32 = 1 << 4;
}

/// The plant's true state at the start of tick `seq` (published on `balance/state`).
///
/// C layout (104 bytes, no padding): `uint64_t seq, sim_time_nanos, tick_nanos; double x_m,
/// v_mps, pitch_rad, pitch_rate_radps, applied_torque_nm; uint8_t active[32]; uint32_t flags,
/// _reserved;` — [`Measurement`] has the same layout; [`Command`] (56 bytes) is `uint64_t seq;
/// double torque_nm; uint8_t controller[32]; uint32_t pid, _reserved;`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("balance::PlantState")]
pub struct PlantState {
    /// Tick number, starting at 0 and increasing by one per tick.
    pub seq: u64,
    /// Simulated time at the start of the tick: `seq * tick_nanos`.
    pub sim_time_nanos: u64,
    /// Length of one tick (1 / rate_hz) in nanoseconds.
    pub tick_nanos: u64,
    /// Cart (axle) position along the track [m].
    pub x_m: f64,
    /// Cart velocity [m/s].
    pub v_mps: f64,
    /// Pitch from upright [rad], positive leaning forward (+x).
    pub pitch_rad: f64,
    /// Pitch rate [rad/s].
    pub pitch_rate_radps: f64,
    /// Wheel torque the plant applied during the previous tick [N·m] (after saturation).
    pub applied_torque_nm: f64,
    /// The controller whose command the plant applies this tick.
    pub active: ControllerName,
    /// Bits from [`flags`].
    pub flags: u32,
    /// Always zero; keeps the size a multiple of 8.
    pub _reserved: u32,
}

/// What the sensors report for tick `seq` (published on `balance/measurement`): the truth
/// plus noise, bias and quantisation. Everything but the four measured channels is copied
/// from the [`PlantState`] of the same tick.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("balance::Measurement")]
pub struct Measurement {
    pub seq: u64,
    pub sim_time_nanos: u64,
    pub tick_nanos: u64,
    pub x_m: f64,
    pub v_mps: f64,
    pub pitch_rad: f64,
    pub pitch_rate_radps: f64,
    /// The torque actually applied during the previous tick (not noisy): controllers in
    /// shadow mode track it so that a swap to them is bumpless.
    pub applied_torque_nm: f64,
    pub active: ControllerName,
    pub flags: u32,
    pub _reserved: u32,
}

/// A controller's wheel-torque command for tick `seq` (published on `balance/command` by
/// every controller, active or shadow).
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, ZeroCopySend)]
#[type_name("balance::Command")]
pub struct Command {
    /// The tick this command answers: the `seq` of the measurement it was computed from.
    pub seq: u64,
    /// Requested wheel torque [N·m], before the plant's saturation.
    pub torque_nm: f64,
    /// Who sent it.
    pub controller: ControllerName,
    /// The sender's process id, so that status can say which process a name belongs to.
    pub pid: u32,
    /// Always zero.
    pub _reserved: u32,
}

/// Why a message from shared memory was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Invalid {
    #[error("a value is not finite")]
    NonFinite,
    #[error("the controller name is not a valid name")]
    BadName,
    #[error("the value is out of range")]
    OutOfRange,
}

impl Measurement {
    /// Checks what a receiver must be able to rely on: finite values and a valid tick length.
    pub fn validate(&self) -> Result<(), Invalid> {
        let values = [
            self.x_m,
            self.v_mps,
            self.pitch_rad,
            self.pitch_rate_radps,
            self.applied_torque_nm,
        ];
        if !values.iter().all(|v| v.is_finite()) {
            return Err(Invalid::NonFinite);
        }
        if self.tick_nanos == 0 {
            return Err(Invalid::OutOfRange);
        }
        Ok(())
    }

    /// Tick length in seconds.
    pub fn dt_secs(&self) -> f64 {
        self.tick_nanos as f64 * 1e-9
    }
}

impl Command {
    /// Checks a command before the plant may apply it: a finite torque within `max_abs_nm`
    /// and a well-formed sender name. Saturation is for honest commands near the limit; a
    /// command beyond `max_abs_nm` is garbage and is never integrated.
    pub fn validate(&self, max_abs_nm: f64) -> Result<(), Invalid> {
        if !self.torque_nm.is_finite() {
            return Err(Invalid::NonFinite);
        }
        if self.torque_nm.abs() > max_abs_nm {
            return Err(Invalid::OutOfRange);
        }
        if !self.controller.is_valid() {
            return Err(Invalid::BadName);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_are_stable() {
        // These sizes are part of the wire contract (see the C layouts above).
        assert_eq!(std::mem::size_of::<PlantState>(), 8 * 8 + 32 + 8);
        assert_eq!(std::mem::size_of::<Measurement>(), 8 * 8 + 32 + 8);
        assert_eq!(std::mem::size_of::<Command>(), 16 + 32 + 8);
        assert_eq!(std::mem::align_of::<PlantState>(), 8);
    }

    #[test]
    fn command_validation() {
        let name = ControllerName::new("pid").unwrap();
        let ok = Command {
            seq: 1,
            torque_nm: 0.5,
            controller: name,
            pid: 1,
            _reserved: 0,
        };
        assert_eq!(ok.validate(1e3), Ok(()));
        for (torque, expect) in [
            (f64::NAN, Invalid::NonFinite),
            (f64::INFINITY, Invalid::NonFinite),
            (2e3, Invalid::OutOfRange),
        ] {
            assert_eq!(
                Command {
                    torque_nm: torque,
                    ..ok
                }
                .validate(1e3),
                Err(expect)
            );
        }
        assert_eq!(
            Command {
                controller: ControllerName::NONE,
                ..ok
            }
            .validate(1e3),
            Err(Invalid::BadName)
        );
    }
}
