//! The halves of the ROS 2 services the drone answers (`wire/srv/`).

use serde::{Deserialize, Serialize};

/// `std_srvs/srv/Trigger_Request`: nothing to say, so rosidl's one placeholder byte.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TriggerRequest {
    /// Always 0: a C struct cannot be empty.
    pub structure_needs_at_least_one_member: u8,
}

/// `std_srvs/srv/Trigger_Response`.
#[cfg_attr(any(test, feature = "arbitrary"), derive(arbitrary::Arbitrary))]
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TriggerResponse {
    /// The command was accepted.
    pub success: bool,
    /// Why not, or what it changed.
    pub message: String,
}
