//! The world arguments shared by the commands that run in a world: `--world`,
//! `--landmarks`, `--start`.
//!
//! `--world` takes a built-in world name, a JSON world file, or a ROS map_server map (a
//! `.yaml` / `.yml` file beside its PGM or PNG image, see `eval::mapserver`). A map has
//! no landmarks or start pose of its own: `--landmarks FILE` (a JSON list
//! `[{"id", "x", "y", "radius"}]`) and `--start X,Y,THETA` supply them. With a JSON or
//! built-in world they replace the world's own, and the world is validated again. Every
//! fault is bad input (exit 2) naming the option, the file and the field.

use std::path::PathBuf;

use eval::mapserver::{is_map_yaml, load_landmarks, map_world, parse_start};
use eval::world::{Pose, World};

use super::CliError;
use super::explore::load_world;

/// `--world`, `--landmarks`, `--start` (flatten into a command's arguments).
#[derive(Debug, Clone, Default, clap::Args)]
pub struct WorldArgs {
    /// World: a built-in name (arena, office, field), a JSON world file, or a ROS
    /// map_server map (`.yaml`/`.yml`, its PGM or PNG image beside it). Default: the
    /// built-in default world.
    #[arg(long)]
    pub world: Option<String>,
    /// Landmarks, a JSON list `[{"id", "x", "y", "radius"}]` (metres): those of a
    /// map_server world; with a JSON or built-in world they replace its own.
    #[arg(long)]
    pub landmarks: Option<PathBuf>,
    /// Start pose `X,Y,THETA` (metres, metres, radians): required with a map_server
    /// world; with a JSON or built-in world it replaces the world's start.
    #[arg(long, allow_hyphen_values = true)]
    pub start: Option<String>,
}

impl WorldArgs {
    /// Load the world (exit 2 naming the fault). A map_server world needs `--start`.
    pub fn load(&self) -> Result<World, CliError> {
        self.load_with_default_start(None)
    }

    /// [`WorldArgs::load`], with `default` as the start of a map_server world when no
    /// `--start` is given (for commands, such as `plan`, whose start is another option).
    pub fn load_with_default_start(&self, default: Option<Pose>) -> Result<World, CliError> {
        let start = match &self.start {
            Some(s) => Some(parse_start(s).map_err(|e| CliError::bad(format!("--start: {e}")))?),
            None => None,
        };
        match self.world.as_deref() {
            Some(spec) if is_map_yaml(spec) => {
                let (pose, note) = match (start, default) {
                    (Some(p), _) => (p, ""),
                    (None, Some(p)) => (p, " (no --start: the start is taken from --from)"),
                    (None, None) => {
                        return Err(CliError::bad(format!(
                            "--world {spec}: a map_server map needs --start X,Y,THETA"
                        )));
                    }
                };
                map_world(std::path::Path::new(spec), self.landmarks.as_deref(), pose)
                    .map_err(|e| CliError::bad(format!("--world{note}: {e}")))
            }
            spec => {
                let mut world = load_world(spec)?;
                if self.landmarks.is_none() && start.is_none() {
                    return Ok(world);
                }
                if let Some(p) = &self.landmarks {
                    world.landmarks = load_landmarks(p)
                        .map_err(|e| CliError::bad(format!("--landmarks: {e}")))?;
                }
                if let Some(p) = start {
                    world.start = p;
                }
                world.validate().map_err(|e| {
                    let opts = match (&self.landmarks, &self.start) {
                        (Some(p), Some(_)) => format!("--landmarks {} / --start", p.display()),
                        (Some(p), None) => format!("--landmarks {}", p.display()),
                        _ => "--start".to_string(),
                    };
                    CliError::bad(format!("{opts}: {e}"))
                })?;
                Ok(world)
            }
        }
    }
}
