//! MAVLink 2 signing as PX4 provisions it (docs.px4.io, "MAVLink Message Signing", v1.18): an
//! autopilot without a key accepts everything and takes a key from SETUP_SIGNING on any link; once
//! it has one, it signs on every link and drops unsigned frames, so a change of key (or an
//! all-zero key, which turns signing off) must come signed with the current one. Nothing changes
//! while armed. PX4 answers SETUP_SIGNING with nothing: the sender knows it took the key when the
//! autopilot's frames come back signed with it.

use mavlink::dialects::common::SETUP_SIGNING_DATA;

/// What a SETUP_SIGNING does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Setup {
    /// Sign with this key on every link from now on.
    Key([u8; 32]),
    /// Signing off: the all-zero key and timestamp, sent signed with the current key.
    Off,
}

/// Why a SETUP_SIGNING was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Refused {
    /// Addressed to another system.
    #[error("addressed to system {0}")]
    NotForUs(u8),
    /// The vehicle is armed.
    #[error("refused while armed")]
    Armed,
    /// The all-zero key with a timestamp, or with no key to turn off.
    #[error("an all-zero key turns signing off only with a zero timestamp, when it is on")]
    BlankKey,
}

/// What `setup`, received by autopilot `sysid` with signing `on` (a frame that reached here under
/// signing passed its check), does; `armed` says whether the motors run.
pub fn setup(setup: &SETUP_SIGNING_DATA, sysid: u8, on: bool, armed: bool) -> Result<Setup, Refused> {
    if setup.target_system != 0 && setup.target_system != sysid {
        return Err(Refused::NotForUs(setup.target_system));
    }
    if armed {
        return Err(Refused::Armed);
    }
    if setup.secret_key == [0; 32] {
        return if on && setup.initial_timestamp == 0 { Ok(Setup::Off) } else { Err(Refused::BlankKey) };
    }
    Ok(Setup::Key(setup.secret_key))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(target_system: u8, key: u8, initial_timestamp: u64) -> SETUP_SIGNING_DATA {
        SETUP_SIGNING_DATA { initial_timestamp, target_system, target_component: 1, secret_key: [key; 32] }
    }

    #[test]
    fn a_key_is_taken_disarmed_and_the_blank_key_turns_signing_off_only_when_on() {
        assert_eq!(setup(&msg(1, 7, 5), 1, false, false), Ok(Setup::Key([7; 32])));
        assert_eq!(setup(&msg(0, 7, 5), 1, true, false), Ok(Setup::Key([7; 32])), "broadcast, a new key");
        assert_eq!(setup(&msg(2, 7, 5), 1, false, false), Err(Refused::NotForUs(2)));
        assert_eq!(setup(&msg(1, 7, 5), 1, false, true), Err(Refused::Armed));
        assert_eq!(setup(&msg(1, 0, 0), 1, true, false), Ok(Setup::Off));
        assert_eq!(setup(&msg(1, 0, 0), 1, false, false), Err(Refused::BlankKey));
        assert_eq!(setup(&msg(1, 0, 9), 1, true, false), Err(Refused::BlankKey));
    }
}
