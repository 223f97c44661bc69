//! Dashboard server (TCP 29999): one text line per command, one line per reply
//! (docs/protocols.md §3, ur_rtde `src/dashboard_client.cpp`).

use crate::error::DecodeError;

/// The greeting line a dashboard server sends on connect.
pub const GREETING: &str = "Connected: Universal Robots Dashboard Server";

/// A dashboard command line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DashboardCommand {
    /// `PolyscopeVersion`.
    PolyscopeVersion,
    /// `get serial number`.
    GetSerialNumber,
    /// `get robot model`.
    GetRobotModel,
    /// `is in remote control` (e-Series: programs from the network run only in remote control).
    IsInRemoteControl,
    /// `play`.
    Play,
    /// `stop`.
    Stop,
    /// `pause`.
    Pause,
    /// `running`.
    Running,
    /// `robotmode`.
    RobotMode,
    /// `safetymode`.
    SafetyMode,
    /// `safetystatus`.
    SafetyStatus,
    /// `programState`.
    ProgramState,
    /// `unlock protective stop`.
    UnlockProtectiveStop,
    /// `power on`.
    PowerOn,
    /// `brake release`.
    BrakeRelease,
    /// `load <file>`.
    Load(String),
    /// Any other line, kept verbatim.
    Other(String),
}

impl DashboardCommand {
    /// The command line, without the newline.
    pub fn line(&self) -> String {
        match self {
            DashboardCommand::PolyscopeVersion => "PolyscopeVersion".into(),
            DashboardCommand::GetSerialNumber => "get serial number".into(),
            DashboardCommand::GetRobotModel => "get robot model".into(),
            DashboardCommand::IsInRemoteControl => "is in remote control".into(),
            DashboardCommand::Play => "play".into(),
            DashboardCommand::Stop => "stop".into(),
            DashboardCommand::Pause => "pause".into(),
            DashboardCommand::Running => "running".into(),
            DashboardCommand::RobotMode => "robotmode".into(),
            DashboardCommand::SafetyMode => "safetymode".into(),
            DashboardCommand::SafetyStatus => "safetystatus".into(),
            DashboardCommand::ProgramState => "programState".into(),
            DashboardCommand::UnlockProtectiveStop => "unlock protective stop".into(),
            DashboardCommand::PowerOn => "power on".into(),
            DashboardCommand::BrakeRelease => "brake release".into(),
            DashboardCommand::Load(f) => format!("load {f}"),
            DashboardCommand::Other(s) => s.clone(),
        }
    }

    /// Parses a received line (trailing `\r\n` ignored).
    pub fn parse(line: &str) -> DashboardCommand {
        let l = line.trim_end_matches(['\r', '\n']).trim();
        match l {
            "PolyscopeVersion" => DashboardCommand::PolyscopeVersion,
            "get serial number" => DashboardCommand::GetSerialNumber,
            "get robot model" => DashboardCommand::GetRobotModel,
            "is in remote control" => DashboardCommand::IsInRemoteControl,
            "play" => DashboardCommand::Play,
            "stop" => DashboardCommand::Stop,
            "pause" => DashboardCommand::Pause,
            "running" => DashboardCommand::Running,
            "robotmode" => DashboardCommand::RobotMode,
            "safetymode" => DashboardCommand::SafetyMode,
            "safetystatus" => DashboardCommand::SafetyStatus,
            "programState" => DashboardCommand::ProgramState,
            "unlock protective stop" => DashboardCommand::UnlockProtectiveStop,
            "power on" => DashboardCommand::PowerOn,
            "brake release" => DashboardCommand::BrakeRelease,
            other => match other.strip_prefix("load ") {
                Some(f) => DashboardCommand::Load(f.to_string()),
                None => DashboardCommand::Other(other.to_string()),
            },
        }
    }
}

/// The longest dashboard line, command or reply, read (bytes, newline excluded). Real
/// replies are under 200 bytes (`PolyscopeVersion`, `load <program>`); a peer that sends more
/// without a newline is refused instead of buffered.
pub const MAX_LINE_LEN: usize = 4096;

/// `robot_mode` (RTDE) and the dashboard `robotmode` reply (docs/protocols.md §1.6).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotMode {
    /// −1.
    NoController,
    /// 0.
    Disconnected,
    /// 1.
    ConfirmSafety,
    /// 2.
    Booting,
    /// 3.
    PowerOff,
    /// 4.
    PowerOn,
    /// 5.
    Idle,
    /// 6.
    Backdrive,
    /// 7: the only mode in which the arm moves under program control.
    Running,
    /// 8.
    UpdatingFirmware,
}

impl RobotMode {
    const ALL: [(RobotMode, i32, &'static str); 10] = [
        (RobotMode::NoController, -1, "NO_CONTROLLER"),
        (RobotMode::Disconnected, 0, "DISCONNECTED"),
        (RobotMode::ConfirmSafety, 1, "CONFIRM_SAFETY"),
        (RobotMode::Booting, 2, "BOOTING"),
        (RobotMode::PowerOff, 3, "POWER_OFF"),
        (RobotMode::PowerOn, 4, "POWER_ON"),
        (RobotMode::Idle, 5, "IDLE"),
        (RobotMode::Backdrive, 6, "BACKDRIVE"),
        (RobotMode::Running, 7, "RUNNING"),
        (RobotMode::UpdatingFirmware, 8, "UPDATING_FIRMWARE"),
    ];
    /// From the RTDE code.
    pub fn from_code(code: i32) -> Option<Self> {
        Self::ALL
            .iter()
            .find(|(_, c, _)| *c == code)
            .map(|(m, _, _)| *m)
    }
    /// The RTDE code.
    pub fn code(self) -> i32 {
        Self::ALL
            .iter()
            .find(|(m, _, _)| *m == self)
            .map_or(-1, |(_, c, _)| *c)
    }
    /// The dashboard spelling (`RUNNING`).
    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(m, _, _)| *m == self)
            .map_or("NO_CONTROLLER", |(_, _, n)| n)
    }
    /// Parses the dashboard reply `Robotmode: RUNNING`.
    pub fn parse_reply(line: &str) -> Result<Self, DecodeError> {
        let v = reply_value(line, "Robotmode:")?;
        Self::ALL
            .iter()
            .find(|(_, _, n)| *n == v)
            .map(|(m, _, _)| *m)
            .ok_or_else(|| DecodeError::BadText {
                what: "dashboard robotmode reply",
                detail: format!("unknown robot mode {v:?}"),
            })
    }
}

/// `safety_mode` (RTDE) and the dashboard `safetymode` reply (docs/protocols.md §1.6).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SafetyMode {
    /// 1: the only mode in which a run may continue.
    Normal,
    /// 2.
    Reduced,
    /// 3.
    ProtectiveStop,
    /// 4.
    Recovery,
    /// 5.
    SafeguardStop,
    /// 6.
    SystemEmergencyStop,
    /// 7.
    RobotEmergencyStop,
    /// 8.
    Violation,
    /// 9.
    Fault,
    /// 10.
    ValidateJointId,
    /// 11.
    UndefinedSafetyMode,
    /// 12.
    AutomaticModeSafeguardStop,
    /// 13.
    SystemThreePositionEnablingStop,
}

impl SafetyMode {
    const ALL: [(SafetyMode, i32, &'static str); 13] = [
        (SafetyMode::Normal, 1, "NORMAL"),
        (SafetyMode::Reduced, 2, "REDUCED"),
        (SafetyMode::ProtectiveStop, 3, "PROTECTIVE_STOP"),
        (SafetyMode::Recovery, 4, "RECOVERY"),
        (SafetyMode::SafeguardStop, 5, "SAFEGUARD_STOP"),
        (SafetyMode::SystemEmergencyStop, 6, "SYSTEM_EMERGENCY_STOP"),
        (SafetyMode::RobotEmergencyStop, 7, "ROBOT_EMERGENCY_STOP"),
        (SafetyMode::Violation, 8, "VIOLATION"),
        (SafetyMode::Fault, 9, "FAULT"),
        (SafetyMode::ValidateJointId, 10, "VALIDATE_JOINT_ID"),
        (SafetyMode::UndefinedSafetyMode, 11, "UNDEFINED_SAFETY_MODE"),
        (
            SafetyMode::AutomaticModeSafeguardStop,
            12,
            "AUTOMATIC_MODE_SAFEGUARD_STOP",
        ),
        (
            SafetyMode::SystemThreePositionEnablingStop,
            13,
            "SYSTEM_THREE_POSITION_ENABLING_STOP",
        ),
    ];
    /// From the RTDE code.
    pub fn from_code(code: i32) -> Option<Self> {
        Self::ALL
            .iter()
            .find(|(_, c, _)| *c == code)
            .map(|(m, _, _)| *m)
    }
    /// The RTDE code.
    pub fn code(self) -> i32 {
        Self::ALL
            .iter()
            .find(|(m, _, _)| *m == self)
            .map_or(11, |(_, c, _)| *c)
    }
    /// The dashboard spelling (`NORMAL`).
    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(m, _, _)| *m == self)
            .map_or("UNDEFINED_SAFETY_MODE", |(_, _, n)| n)
    }
    /// Parses the dashboard reply `Safetymode: NORMAL`.
    pub fn parse_reply(line: &str) -> Result<Self, DecodeError> {
        let v = reply_value(line, "Safetymode:")?;
        Self::ALL
            .iter()
            .find(|(_, _, n)| *n == v)
            .map(|(m, _, _)| *m)
            .ok_or_else(|| DecodeError::BadText {
                what: "dashboard safetymode reply",
                detail: format!("unknown safety mode {v:?}"),
            })
    }
}

fn reply_value<'a>(line: &'a str, prefix: &'static str) -> Result<&'a str, DecodeError> {
    line.trim()
        .strip_prefix(prefix)
        .map(str::trim)
        .ok_or_else(|| DecodeError::BadText {
            what: "dashboard reply",
            detail: format!("expected {prefix:?} at the start of {line:?}"),
        })
}

/// Whether a yes/no reply (`true`, `Program running: true`) says yes: lower-cased, contains
/// `true` (ur_rtde's check).
pub fn reply_is_true(line: &str) -> bool {
    line.to_ascii_lowercase().contains("true")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_round_trip() {
        for c in [
            DashboardCommand::PolyscopeVersion,
            DashboardCommand::IsInRemoteControl,
            DashboardCommand::Play,
            DashboardCommand::Stop,
            DashboardCommand::RobotMode,
            DashboardCommand::SafetyMode,
            DashboardCommand::Load("a.urp".into()),
            DashboardCommand::Other("popup hi".into()),
        ] {
            assert_eq!(DashboardCommand::parse(&format!("{}\n", c.line())), c);
        }
    }

    #[test]
    fn replies_parse() {
        assert_eq!(
            RobotMode::parse_reply("Robotmode: RUNNING\n"),
            Ok(RobotMode::Running)
        );
        assert_eq!(
            SafetyMode::parse_reply("Safetymode: PROTECTIVE_STOP"),
            Ok(SafetyMode::ProtectiveStop)
        );
        assert!(SafetyMode::parse_reply("could not understand: 'x'").is_err());
        assert!(reply_is_true("Program running: true"));
        assert!(!reply_is_true("false"));
        assert_eq!(SafetyMode::from_code(3), Some(SafetyMode::ProtectiveStop));
        assert_eq!(RobotMode::Running.code(), 7);
    }
}
