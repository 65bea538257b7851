//! The text commands of the `trical-sim` binary's standard input (also usable by any embedder):
//! parsing a line into a [`ConsoleCommand`] and running it on a [`RunningBench`].

use trical_solver::Mounting;

use crate::bench::RunningBench;
use crate::error::SimError;
use crate::faults::Fault;
use crate::physics::Attitude;
use crate::role::Role;

/// The help text of the console.
pub const CONSOLE_HELP: &str = "\
commands:
  turn <deg>                      the operator turns the manual head to <deg> now
  target <deg>                    announce a target: the operator turns there after the delay
  mount M1|M2|M3                  the operator mounts the block
  check <beta_deg>                the gravity-check attitude with tilt beta
  temp <celsius>                  set the block's temperature
  setpoint <celsius>              set the chamber's set point (front panel)
  fault delay <role> <n> <wall_s> delay the next n replies by wall_s wall-clock seconds
  fault drop <role> [n]           drop the next n replies (default 1)
  fault garble <role> [n]         garble the next n replies
  fault crc <role> [n]            invert the last byte of the next n replies (Modbus CRC error)
  fault overload <role> [n]       the next n READ? replies are overloads
  fault vanish <role>             the port disappears (its pty is closed)
  fault return <role>             the port comes back on a new pty
  fault jitter <arcsec>           the readout wanders by +-arcsec (0: off)
  fault encoder-error on|off      the readout reports an encoder fault
  fault stall                     the stage stalls in DISABLE (recover with MM1)
  fault wrong-mount M1|M2|M3|none the block is physically in this mounting
  fault clear                     clear every fault (not a vanished port)
  ports                           print the ports
  truth                           print the true state
  help                            this text
  quit                            stop the bench and exit (also end of input)
roles: dmm_x dmm_y dmm_z scanner readout stage chamber";

/// One console command.
#[derive(Debug, Clone, PartialEq)]
pub enum ConsoleCommand {
    /// Print [`CONSOLE_HELP`].
    Help,
    /// Turn the manual head now, degrees.
    Turn(f64),
    /// Announce a target to the operator, degrees.
    Target(f64),
    /// Mount the block.
    Mount(Mounting),
    /// The check attitude, beta in degrees.
    Check(f64),
    /// The block's temperature, C.
    Temperature(f64),
    /// The chamber's set point, C.
    SetPoint(f64),
    /// Inject a fault.
    Fault(Fault),
    /// Print the ports.
    Ports,
    /// Print the truth.
    Truth,
    /// Stop.
    Quit,
}

fn number(word: Option<&&str>, what: &str) -> Result<f64, SimError> {
    let word = word.ok_or_else(|| SimError::Command(format!("missing {what}")))?;
    word.parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| SimError::Command(format!("{what} must be a number, got {word:?}")))
}

fn count(word: Option<&&str>) -> Result<u32, SimError> {
    match word {
        None => Ok(1),
        Some(w) => w
            .parse::<u32>()
            .map_err(|_| SimError::Command(format!("count must be a whole number, got {w:?}"))),
    }
}

fn role(word: Option<&&str>) -> Result<Role, SimError> {
    Ok(word
        .ok_or_else(|| SimError::Command("missing role".into()))?
        .parse::<Role>()?)
}

fn mounting(word: Option<&&str>) -> Result<Mounting, SimError> {
    let word = word.ok_or_else(|| SimError::Command("missing mounting".into()))?;
    word.parse::<Mounting>()
        .map_err(|e| SimError::Command(e.to_string()))
}

fn parse_fault(words: &[&str]) -> Result<Fault, SimError> {
    let kind = words
        .first()
        .ok_or_else(|| SimError::Command("missing fault kind".into()))?;
    Ok(match kind.to_ascii_lowercase().as_str() {
        "delay" => Fault::DelayReplies {
            role: role(words.get(1))?,
            count: count(words.get(2))?,
            wall_delay_s: number(words.get(3), "delay in seconds")?,
        },
        "drop" => Fault::DropReplies {
            role: role(words.get(1))?,
            count: count(words.get(2))?,
        },
        "garble" => Fault::GarbleReplies {
            role: role(words.get(1))?,
            count: count(words.get(2))?,
        },
        "crc" => Fault::CorruptCrc {
            role: role(words.get(1))?,
            count: count(words.get(2))?,
        },
        "overload" => Fault::Overload {
            role: role(words.get(1))?,
            count: count(words.get(2))?,
        },
        "vanish" => Fault::Vanish {
            role: role(words.get(1))?,
        },
        "return" | "reappear" => Fault::Reappear {
            role: role(words.get(1))?,
        },
        "jitter" => Fault::EncoderJitter {
            amplitude_arcsec: number(words.get(1), "amplitude in arc-seconds")?,
        },
        "encoder-error" => Fault::EncoderError {
            active: match words.get(1).map(|w| w.to_ascii_lowercase()).as_deref() {
                Some("on") => true,
                Some("off") => false,
                _ => return Err(SimError::Command("encoder-error takes on or off".into())),
            },
        },
        "stall" => Fault::StageStall,
        "wrong-mount" => Fault::WrongMounting {
            actual: match words.get(1) {
                Some(w) if w.eq_ignore_ascii_case("none") => None,
                other => Some(mounting(other)?),
            },
        },
        "clear" => Fault::Clear,
        other => {
            return Err(SimError::Command(format!(
                "unknown fault {other:?} (try help)"
            )))
        }
    })
}

/// Parses one line; `Ok(None)` for a blank line or a `#` comment.
pub fn parse_console_line(line: &str) -> Result<Option<ConsoleCommand>, SimError> {
    let words: Vec<&str> = line.split_whitespace().collect();
    let Some(first) = words.first() else {
        return Ok(None);
    };
    if first.starts_with('#') {
        return Ok(None);
    }
    let command = match first.to_ascii_lowercase().as_str() {
        "help" | "?" => ConsoleCommand::Help,
        "turn" => ConsoleCommand::Turn(number(words.get(1), "angle in degrees")?),
        "target" => ConsoleCommand::Target(number(words.get(1), "angle in degrees")?),
        "mount" => ConsoleCommand::Mount(mounting(words.get(1))?),
        "check" => ConsoleCommand::Check(number(words.get(1), "beta in degrees")?),
        "temp" | "temperature" => {
            ConsoleCommand::Temperature(number(words.get(1), "temperature in C")?)
        }
        "setpoint" | "sp" => ConsoleCommand::SetPoint(number(words.get(1), "set point in C")?),
        "fault" => ConsoleCommand::Fault(parse_fault(&words[1..])?),
        "ports" => ConsoleCommand::Ports,
        "truth" => ConsoleCommand::Truth,
        "quit" | "exit" => ConsoleCommand::Quit,
        other => {
            return Err(SimError::Command(format!(
                "unknown command {other:?} (try help)"
            )))
        }
    };
    Ok(Some(command))
}

fn attitude_text(attitude: Attitude) -> String {
    match attitude {
        Attitude::Mounted(m) => m.to_string(),
        Attitude::Check { beta_deg } => format!("check attitude, beta {beta_deg} deg"),
    }
}

/// Runs a command on the bench; returns the text to show (`Quit` does nothing here).
pub fn run_console_command(
    bench: &RunningBench,
    command: &ConsoleCommand,
) -> Result<String, SimError> {
    Ok(match command {
        ConsoleCommand::Help => CONSOLE_HELP.to_string(),
        ConsoleCommand::Turn(deg) => {
            bench.turn_head_to(*deg)?;
            format!(
                "head turned to {deg} deg (true shaft {:.6} deg)",
                bench.truth().shaft_deg
            )
        }
        ConsoleCommand::Target(deg) => {
            bench.announce_target(*deg)?;
            format!("operator told to turn to {deg} deg")
        }
        ConsoleCommand::Mount(m) => {
            bench.set_mounting(*m);
            format!("block mounted in {m}")
        }
        ConsoleCommand::Check(beta) => {
            bench.set_check_attitude(*beta)?;
            format!("block in the check attitude, beta {beta} deg")
        }
        ConsoleCommand::Temperature(t) => {
            bench.set_block_temperature_c(*t)?;
            format!("block at {t} C")
        }
        ConsoleCommand::SetPoint(t) => {
            bench.set_chamber_set_point_c(*t)?;
            format!("chamber set point {t} C")
        }
        ConsoleCommand::Fault(Fault::Reappear { role }) => {
            let path = bench.reappear(*role)?;
            format!("{role} = \"{path}\"")
        }
        ConsoleCommand::Fault(fault) => {
            bench.inject(fault.clone())?;
            format!("fault injected: {fault:?}")
        }
        ConsoleCommand::Ports => bench.ports_toml().trim_end().to_string(),
        ConsoleCommand::Truth => {
            let t = bench.truth();
            let f = t.specific_force_g;
            let u = t.voltages_v;
            format!(
                "sim time {:.3} s; requested {}, physical {}; shaft {:.6} deg\n\
                 specific force [{:.9}, {:.9}, {:.9}] g; voltages [{:.9}, {:.9}, {:.9}] V; block {} C",
                t.sim_time_s,
                attitude_text(t.requested_attitude),
                attitude_text(t.physical_attitude),
                t.shaft_deg,
                f[0],
                f[1],
                f[2],
                u[0],
                u[1],
                u[2],
                t.block_temperature_c
            ) + &match (t.chamber_air_c, t.chamber_set_point_c) {
                (Some(air), Some(sp)) => format!("; chamber air {air:.3} C, set point {sp} C"),
                _ => String::new(),
            }
        }
        ConsoleCommand::Quit => String::new(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_command() {
        let p = |s: &str| parse_console_line(s).unwrap().unwrap();
        assert_eq!(p("turn 45"), ConsoleCommand::Turn(45.0));
        assert_eq!(p("mount M2"), ConsoleCommand::Mount(Mounting::M2));
        assert_eq!(
            p("fault garble dmm_y 2"),
            ConsoleCommand::Fault(Fault::GarbleReplies {
                role: Role::DmmY,
                count: 2
            })
        );
        assert_eq!(
            p("fault vanish dmm_x"),
            ConsoleCommand::Fault(Fault::Vanish { role: Role::DmmX })
        );
        assert_eq!(
            p("fault delay stage 3 0.5"),
            ConsoleCommand::Fault(Fault::DelayReplies {
                role: Role::Stage,
                count: 3,
                wall_delay_s: 0.5
            })
        );
        assert_eq!(
            p("fault wrong-mount none"),
            ConsoleCommand::Fault(Fault::WrongMounting { actual: None })
        );
        assert_eq!(p("fault stall"), ConsoleCommand::Fault(Fault::StageStall));
        assert_eq!(
            p("fault crc chamber 2"),
            ConsoleCommand::Fault(Fault::CorruptCrc {
                role: Role::Chamber,
                count: 2
            })
        );
        assert_eq!(p("setpoint -40"), ConsoleCommand::SetPoint(-40.0));
        assert_eq!(p("QUIT"), ConsoleCommand::Quit);
        assert_eq!(parse_console_line("   ").unwrap(), None);
        assert_eq!(parse_console_line("# note").unwrap(), None);
        for bad in [
            "turn",
            "turn x",
            "mount M4",
            "fault",
            "fault drop dmm_q",
            "fault encoder-error",
            "fly",
        ] {
            assert!(parse_console_line(bad).is_err(), "{bad}");
        }
    }
}
