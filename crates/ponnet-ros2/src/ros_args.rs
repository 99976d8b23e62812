//! ROS 2's way to configure a node: `--ros-args -p name:=value`, `--params-file FILE`
//! and `-r __node:=name`, turned into the node's own flags (a parameter `camera_height` is
//! the flag `--camera-height`), so that one parser checks both.
//!
//! A parameters file is ROS 2's YAML: a section per node (`ponnet:` or `/ponnet:`; `/**:`
//! for every node), each with `ros__parameters:`. The wildcard section applies first, then
//! the node's own, then `-p` in command-line order: a later value wins, as in rclcpp.

use std::path::{Path, PathBuf};

use yaml_rust2::{Yaml, YamlLoader};

/// A parameter the node has: its name and whether it takes a value (a flag like `overlays`
/// does not: `true` sets it, `false` leaves it unset).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ParamSpec {
    /// The ROS name (`camera_height`); the flag is `--camera-height`.
    pub name: String,
    /// Whether the flag takes a value.
    pub takes_value: bool,
}

/// Why the ROS arguments cannot be used; each names the argument or file and the rule.
#[derive(Debug, thiserror::Error)]
pub enum RosArgsError {
    /// `-p` without `name:=value`, or a flag of `--ros-args` without its argument.
    #[error("--ros-args: {arg:?}: {rule}")]
    Syntax {
        /// The argument.
        arg: String,
        /// What it must look like.
        rule: &'static str,
    },
    /// A ROS argument the node does not implement.
    #[error("--ros-args: {arg:?} is not supported by this node ({hint})")]
    Unsupported {
        /// The argument.
        arg: String,
        /// What to use instead.
        hint: &'static str,
    },
    /// A parameter the node does not have.
    #[error("{source_name}: parameter {name:?} is not one of this node's: {known}")]
    UnknownParameter {
        /// `-p` or the file.
        source_name: String,
        /// The parameter.
        name: String,
        /// The node's parameters.
        known: String,
    },
    /// A value of a type the parameter cannot take.
    #[error("{source_name}: parameter {name}: {rule}")]
    Value {
        /// `-p` or the file.
        source_name: String,
        /// The parameter.
        name: String,
        /// The rule broken.
        rule: ValueRule,
    },
    /// The parameters file cannot be read.
    #[error("--params-file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The parameters file is not ROS 2 parameter YAML.
    #[error("--params-file {path}: {rule}")]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        rule: String,
    },
}

/// `args` (the program name first) with the part from `--ros-args` to `--` or the end
/// replaced by the flags it sets. The node name for the file's sections is the
/// `-r __node:=` remapping, else `--node-name` before `--ros-args`, else `default_node`.
pub fn expand(
    args: Vec<String>,
    known: &[ParamSpec],
    default_node: &str,
) -> Result<Vec<String>, RosArgsError> {
    let Some(start) = args.iter().position(|a| a == "--ros-args") else {
        return Ok(args);
    };
    let mut out = args[..start].to_vec();
    let rest = &args[start + 1..];
    let end = rest.iter().position(|a| a == "--").unwrap_or(rest.len());
    let ros = parse(&rest[..end])?;
    let node = ros
        .node_name
        .clone()
        .or_else(|| flag_value(&out, "--node-name"))
        .unwrap_or_else(|| default_node.to_string());
    let mut values: Vec<(String, String, Yaml)> = Vec::new();
    for file in &ros.files {
        for (name, value) in file_params(file, &node)? {
            values.push((file.display().to_string(), name, value));
        }
    }
    for (name, value) in ros.params {
        values.push(("-p".into(), name, value));
    }
    if let Some(name) = ros.node_name {
        values.push(("-r __node".into(), "node_name".into(), Yaml::String(name)));
    }
    out.extend(flags(values, known)?);
    out.extend(rest.get(end + 1..).unwrap_or_default().iter().cloned());
    Ok(out)
}

/// What `--ros-args … [--]` asked for.
#[derive(Debug, Default)]
struct RosArgs {
    params: Vec<(String, Yaml)>,
    files: Vec<PathBuf>,
    node_name: Option<String>,
}

fn parse(args: &[String]) -> Result<RosArgs, RosArgsError> {
    let mut ros = RosArgs::default();
    let mut it = args.iter();
    while let Some(arg) = it.next() {
        let mut operand = |rule| {
            it.next().cloned().ok_or(RosArgsError::Syntax {
                arg: arg.clone(),
                rule,
            })
        };
        match arg.as_str() {
            "-p" | "--param" => {
                let assignment = operand("needs name:=value")?;
                let (name, value) = split_assignment(&assignment)?;
                ros.params.push((name.to_string(), scalar(value)));
            }
            "--params-file" => ros.files.push(operand("needs a file")?.into()),
            "-r" | "--remap" => {
                let assignment = operand("needs from:=to")?;
                match split_assignment(&assignment)? {
                    ("__node" | "__name", name) => ros.node_name = Some(name.to_string()),
                    _ => {
                        return Err(RosArgsError::Unsupported {
                            arg: assignment,
                            hint: "set the topics with -p rgb_topic:=…, depth_topic:=…, \
                                   camera_info_topic:=…, output_prefix:=…",
                        });
                    }
                }
            }
            other => {
                return Err(RosArgsError::Unsupported {
                    arg: other.to_string(),
                    hint: "supported: -p/--param name:=value, --params-file FILE, \
                           -r/--remap __node:=name",
                });
            }
        }
    }
    Ok(ros)
}

fn split_assignment(s: &str) -> Result<(&str, &str), RosArgsError> {
    s.split_once(":=")
        .filter(|(name, _)| !name.is_empty())
        .ok_or(RosArgsError::Syntax {
            arg: s.to_string(),
            rule: "must be name:=value",
        })
}

/// A `-p` value as ROS reads it: YAML (`true`, `1.5`, `[1, 2]`), else the string itself.
fn scalar(value: &str) -> Yaml {
    match YamlLoader::load_from_str(value) {
        Ok(mut docs) if docs.len() == 1 => docs.remove(0),
        _ => Yaml::String(value.to_string()),
    }
}

/// The value of `--flag VALUE` or `--flag=VALUE` among `args`.
fn flag_value(args: &[String], flag: &str) -> Option<String> {
    let eq = format!("{flag}=");
    args.iter().enumerate().find_map(|(i, a)| {
        if a == flag {
            args.get(i + 1).cloned()
        } else {
            a.strip_prefix(&eq).map(str::to_string)
        }
    })
}

/// The parameters of `node` in a parameters file: the `/**` section's, then the node's.
fn file_params(path: &Path, node: &str) -> Result<Vec<(String, Yaml)>, RosArgsError> {
    let err = |rule: String| RosArgsError::File {
        path: path.to_path_buf(),
        rule,
    };
    let text = std::fs::read_to_string(path).map_err(|source| RosArgsError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let docs = YamlLoader::load_from_str(&text).map_err(|e| err(e.to_string()))?;
    let Some(Yaml::Hash(sections)) = docs.into_iter().next() else {
        return Err(err(
            "must be a mapping of node names to ros__parameters".into()
        ));
    };
    let node = node.trim_start_matches('/');
    let mut names = Vec::new();
    let mut out = Vec::new();
    for wanted in ["**", node] {
        for (key, section) in &sections {
            let key = key
                .as_str()
                .ok_or_else(|| err(format!("section {} is not a name", shown(key))))?;
            if key.trim_start_matches('/') != wanted {
                continue;
            }
            names.push(key.to_string());
            let params = match section {
                Yaml::Hash(h) => h.get(&Yaml::String("ros__parameters".into())),
                _ => None,
            };
            let Some(Yaml::Hash(params)) = params else {
                return Err(err(format!(
                    "section {key}: needs a ros__parameters mapping"
                )));
            };
            for (name, value) in params {
                let name = name
                    .as_str()
                    .ok_or_else(|| err(format!("{key}: {} is not a name", shown(name))))?;
                out.push((name.to_string(), value.clone()));
            }
        }
    }
    if names.is_empty() {
        let found: Vec<&str> = sections.keys().filter_map(Yaml::as_str).collect();
        return Err(err(format!(
            "no section for node /{node} nor /** (sections: {})",
            found.join(", ")
        )));
    }
    Ok(out)
}

/// The rule a parameter's value breaks (the value as written).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ValueRule {
    /// A flag without a value takes `true` or `false`.
    #[error("must be true or false, not {0}")]
    NotBoolean(String),
    /// A flag with a value takes a scalar or a list of them.
    #[error("must be a string, number, boolean or a list of them, not {0}")]
    NotScalar(String),
}

/// What a parameter asks of its flag.
#[derive(Debug, Clone, PartialEq, Eq)]
enum Setting {
    /// `--flag VALUE`.
    Value(String),
    /// `--flag` (a boolean parameter `true`).
    Set,
    /// No flag (a boolean parameter `false`).
    Unset,
}

/// The flags for `(source, name, value)` in order; a later value of a name replaces an
/// earlier one.
fn flags(
    values: Vec<(String, String, Yaml)>,
    known: &[ParamSpec],
) -> Result<Vec<String>, RosArgsError> {
    let mut chosen: Vec<(&ParamSpec, Setting)> = Vec::new();
    for (source_name, name, value) in values {
        let Some(spec) = known.iter().find(|p| p.name == name) else {
            let known = known.iter().map(|p| p.name.as_str()).collect::<Vec<_>>();
            return Err(RosArgsError::UnknownParameter {
                source_name,
                name,
                known: known.join(", "),
            });
        };
        let setting = setting(&value, spec.takes_value).map_err(|rule| RosArgsError::Value {
            source_name,
            name,
            rule,
        })?;
        chosen.retain(|(p, _)| p.name != spec.name);
        chosen.push((spec, setting));
    }
    let mut out = Vec::new();
    for (spec, setting) in chosen {
        let flag = format!("--{}", spec.name.replace('_', "-"));
        match setting {
            Setting::Value(v) => out.extend([flag, v]),
            Setting::Set => out.push(flag),
            Setting::Unset => {}
        }
    }
    Ok(out)
}

/// A value as its flag's setting: scalars as written, a list of scalars comma-joined
/// (`roi: [24, 16, 48, 48]` → `24,16,48,48`); a flag without a value takes a boolean. The
/// error is the rule the value breaks.
fn setting(value: &Yaml, takes_value: bool) -> Result<Setting, ValueRule> {
    match value {
        Yaml::Boolean(true) if !takes_value => Ok(Setting::Set),
        Yaml::Boolean(false) if !takes_value => Ok(Setting::Unset),
        other if !takes_value => Err(ValueRule::NotBoolean(shown(other))),
        Yaml::Array(items) => {
            let items: Result<Vec<String>, ValueRule> = items.iter().map(scalar_text).collect();
            Ok(Setting::Value(items?.join(",")))
        }
        other => scalar_text(other).map(Setting::Value),
    }
}

fn scalar_text(value: &Yaml) -> Result<String, ValueRule> {
    match value {
        Yaml::String(s) | Yaml::Real(s) => Ok(s.clone()),
        Yaml::Integer(i) => Ok(i.to_string()),
        Yaml::Boolean(b) => Ok(b.to_string()),
        other => Err(ValueRule::NotScalar(shown(other))),
    }
}

/// A YAML value as a reader would write it.
fn shown(value: &Yaml) -> String {
    match value {
        Yaml::String(s) => format!("{s:?}"),
        Yaml::Real(s) => s.clone(),
        Yaml::Integer(i) => i.to_string(),
        Yaml::Boolean(b) => b.to_string(),
        Yaml::Array(_) => "a list".into(),
        Yaml::Hash(_) => "a mapping".into(),
        Yaml::Null => "nothing (null)".into(),
        _ => format!("{value:?}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn known() -> Vec<ParamSpec> {
        let spec = |name: &str, takes_value| ParamSpec {
            name: name.into(),
            takes_value,
        };
        vec![
            spec("checkpoint", true),
            spec("roi", true),
            spec("camera_height", true),
            spec("node_name", true),
            spec("overlays", false),
        ]
    }

    fn args(s: &str) -> Vec<String> {
        s.split_whitespace().map(str::to_string).collect()
    }

    fn expanded(s: &str) -> Result<Vec<String>, RosArgsError> {
        expand(args(s), &known(), "ponnet")
    }

    #[test]
    fn parameters_become_flags() {
        let out = expanded("node --checkpoint a.st --ros-args -p roi:=[1,2,3,4] -p camera_height:=1.1 -p overlays:=true").unwrap();
        assert_eq!(
            out,
            args("node --checkpoint a.st --roi 1,2,3,4 --camera-height 1.1 --overlays")
        );
        // A later value wins; `false` drops a flag; `--` ends the ROS arguments.
        let out = expanded(
            "node --ros-args -p roi:=1,2,3,4 -p roi:=5,6,7,8 -p overlays:=false -- --checkpoint x",
        )
        .unwrap();
        assert_eq!(out, args("node --roi 5,6,7,8 --checkpoint x"));
        assert_eq!(
            expanded("node --roi 1,1,1,1").unwrap(),
            args("node --roi 1,1,1,1")
        );
    }

    #[test]
    fn a_parameters_file_by_node_then_command_line() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("p.yaml");
        std::fs::write(
            &file,
            "/**:\n  ros__parameters:\n    camera_height: 0.9\n    roi: [0, 0, 8, 8]\n\
             other_node:\n  ros__parameters:\n    unknown_here: 1\n\
             /arm_camera:\n  ros__parameters:\n    roi: [10, 20, 30, 40]\n    checkpoint: c.safetensors\n",
        )
        .unwrap();
        let f = file.display();
        // The wildcard section, then the node's (renamed by -r __node:=), then -p.
        let out = expanded(&format!(
            "n --ros-args --params-file {f} -r __node:=arm_camera -p camera_height:=1.2"
        ))
        .unwrap();
        assert_eq!(
            out,
            args(
                "n --roi 10,20,30,40 --checkpoint c.safetensors --camera-height 1.2 --node-name arm_camera"
            )
        );
        // Without a section for the node (or /**): an error naming the file and sections.
        std::fs::write(
            &file,
            "other_node:\n  ros__parameters:\n    roi: [1, 2, 3, 4]\n",
        )
        .unwrap();
        let e = expanded(&format!("n --ros-args --params-file {f}"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&format!("--params-file {f}"))
                && e.contains("no section for node /ponnet")
                && e.contains("other_node"),
            "{e}"
        );
    }

    #[test]
    fn what_cannot_be_used_is_named() {
        let cases = [
            (
                "n --ros-args -p rooi:=1",
                "-p: parameter \"rooi\" is not one of this node's: checkpoint, roi",
            ),
            ("n --ros-args -p roi", "\"roi\": must be name:=value"),
            ("n --ros-args -p", "\"-p\": needs name:=value"),
            (
                "n --ros-args -p overlays:=yes_please",
                "parameter overlays: must be true or false, not \"yes_please\"",
            ),
            (
                "n --ros-args -p roi:={a:1}",
                "parameter roi: must be a string, number, boolean or a list of them, not a mapping",
            ),
            (
                "n --ros-args -r /camera:=/cam",
                "\"/camera:=/cam\" is not supported",
            ),
            (
                "n --ros-args --log-level debug",
                "\"--log-level\" is not supported",
            ),
            (
                "n --ros-args --params-file /nonexistent/p.yaml",
                "--params-file /nonexistent/p.yaml: ",
            ),
        ];
        for (line, want) in cases {
            let e = expanded(line).unwrap_err().to_string();
            assert!(e.contains(want), "{line}: {e}");
        }
    }
}
