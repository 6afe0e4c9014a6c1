//! Packages the FMUs: builds the release library, generates each model description from the
//! declared interfaces and writes `target/fmu/agvnav.fmu`, `agvplant.fmu`, `agvpass.fmu` (the
//! benchmark model) and `agv_closed_loop.ssp`.
//!
//! Usage: `cargo run --release -p fmu [-- [--no-build] [--platforms LIST] [--profile NAME]
//! [--out DIR] [--config FILE]]`.
//!
//! `--config` packages the FMUs for another robot: its configuration (as `robot config` prints
//! it) gives the sonars (their number too) and every parameter's start value, and ships in the
//! FMUs' resources. The reference results, which belong to the default configuration, are then
//! left out of the documentation.
//!
//! `--profile` builds (or, with `--no-build`, takes) the libraries of another cargo profile
//! than `release`, and `--out` writes the files to DIR instead of `target/fmu`: the Python tests
//! package the `fast-release` libraries, which build in less time and compute the same bits,
//! into their own folder, and leave `target/fmu` to the release build.
//!
//! The FMUs carry binaries for `linux64` (this machine's build) and, when their targets can be
//! built here (`scripts/cross-tools` installs what they need), for `win64` (Rust's
//! `x86_64-pc-windows-gnu` standard library and the `x86_64-w64-mingw32-gcc` linker) and for
//! `aarch64-linux` (64-bit ARM Linux: Rust's `aarch64-unknown-linux-gnu` standard library and
//! cargo-zigbuild), the folder FMI 2.0.4 names for platforms that FMI 2.0 does not, after FMI 3.0's
//! platform tuples, and for `darwin64` (one universal library for Intel and Apple silicon Macs:
//! Rust's two `apple-darwin` standard libraries and cargo-zigbuild).
//! `--platforms linux64,win64,aarch64-linux,darwin64` requires the platforms listed and fails if
//! one cannot be built.
//! The Linux binaries are linked against glibc 2.17 with cargo-zigbuild where it is at hand, so
//! that they load on older Linux systems than this one.
//! Without `--no-build` it builds each platform's library first: `cargo zigbuild --profile
//! release -p fmu --lib --target T` for the Linux and macOS ones (or, without cargo-zigbuild,
//! `cargo build --profile release -p fmu --lib` for linux64, a no-op under `cargo run
//! --release`, which has built the library already) and `cargo build` with the `--target` for
//! win64.

use agvfmu::instance::{specs_for, CONFIG_FILE};
use agvfmu::spec::{Causality, ModelSpec, VarType};
use agvfmu::xml::{escape, model_description};
use anyhow::{bail, Context, Result};
use models::config::Config;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use zip::write::SimpleFileOptions;

/// A line of the packager's report on standard output. The FMUs are the result; a report line
/// that cannot be written (its reader went away) is dropped rather than panicking mid-package
/// as `println!` did, which left the output folder half written.
macro_rules! say {
    ($($arg:tt)*) => {{
        let _ = writeln!(std::io::stdout(), $($arg)*);
    }};
}

fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

fn target_dir(root: &Path) -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target"))
}

fn zip_files(out: &Path, files: &[(String, Vec<u8>)]) -> Result<()> {
    let file =
        std::fs::File::create(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut zip = zip::ZipWriter::new(file);
    let opts = SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .unix_permissions(0o644);
    for (name, data) in files {
        zip.start_file(name.as_str(), opts)?;
        zip.write_all(data)?;
    }
    zip.finish()?;
    Ok(())
}

fn documentation(spec: &ModelSpec) -> String {
    let mut rows = String::new();
    for v in &spec.vars {
        rows.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n",
            escape(&v.name),
            v.vr,
            v.causality.as_str(),
            v.unit.unwrap_or(""),
            escape(&v.description)
        ));
    }
    format!(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{id}</title></head><body>\n<h1>{id}</h1>\n<p>{d}.</p>\n\
<p>The reference result <code>{id}_ref.csv</code> beside this page comes from the Rust core; see the project README.</p>\n\
<p>No input feeds straight through to an output: the outputs change in doStep (and at initialization, reset and a restored state), never because an input was set.</p>\n\
<table><tr><th>name</th><th>value reference</th><th>causality</th><th>unit</th><th>description</th></tr>\n{rows}</table>\n</body></html>\n",
        id = spec.model_identifier,
        d = escape(spec.description),
    )
}

/// The Rust target of the win64 binaries, and the linker it needs.
const WIN64_TARGET: &str = "x86_64-pc-windows-gnu";
const WIN64_LINKER: &str = "x86_64-w64-mingw32-gcc";

/// The Rust target of the aarch64-linux binaries (linked by cargo-zigbuild).
const AARCH64_TARGET: &str = "aarch64-unknown-linux-gnu";

/// The darwin64 binaries: one universal library for Intel and Apple silicon Macs, linked by
/// cargo-zigbuild (zig supplies macOS's system library, so no macOS SDK is needed), for
/// macOS 11 or later.
const DARWIN_TARGET: &str = "universal2-apple-darwin";
const DARWIN_SLICES: [&str; 2] = ["x86_64-apple-darwin", "aarch64-apple-darwin"];
const MACOS_BASELINE: &str = "11.0";

/// A platform of the FMUs' `binaries/` folder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Platform {
    Linux64,
    Win64,
    Aarch64Linux,
    Darwin64,
}

impl Platform {
    const ALL: [Platform; 4] = [
        Platform::Linux64,
        Platform::Win64,
        Platform::Aarch64Linux,
        Platform::Darwin64,
    ];

    fn parse(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == name)
            .with_context(|| format!("unknown platform {name:?} (known: {})", Self::names(", ")))
    }

    /// Every platform's name, joined by `sep`.
    fn names(sep: &str) -> String {
        Self::ALL.map(Platform::name).join(sep)
    }

    /// The platform's folder under `binaries/`.
    fn name(self) -> &'static str {
        match self {
            Platform::Linux64 => "linux64",
            Platform::Win64 => "win64",
            Platform::Aarch64Linux => "aarch64-linux",
            Platform::Darwin64 => "darwin64",
        }
    }

    /// The binary's name in the FMU, for the model `id`.
    fn binary(self, id: &str) -> String {
        let ext = match self {
            Platform::Win64 => "dll",
            Platform::Darwin64 => "dylib",
            Platform::Linux64 | Platform::Aarch64Linux => "so",
        };
        format!("binaries/{}/{id}.{ext}", self.name())
    }
}

/// The glibc the linux64 binaries are linked against when cargo-zigbuild is at hand: they then
/// load on every x86-64 Linux of the last decade, not only on those as new as this machine.
const GLIBC_BASELINE: &str = "2.17";
const LINUX64_TARGET: &str = "x86_64-unknown-linux-gnu";

/// The cargo-zigbuild that links the Linux and macOS binaries, and the folder to put first on
/// `PATH` for it (where zig sits beside it).
struct Zigbuild {
    exe: PathBuf,
    bin: Option<PathBuf>,
}

impl Zigbuild {
    /// The one in the tools folder that `scripts/cross-tools` fills, or on `PATH`.
    fn find(target: &Path) -> Option<Zigbuild> {
        let bin = target.join("cross-tools/venv/bin");
        let exe = bin.join("cargo-zigbuild");
        if exe.is_file() {
            return Some(Zigbuild {
                exe,
                bin: Some(bin),
            });
        }
        let path = std::env::var_os("PATH")?;
        std::env::split_paths(&path)
            .map(|d| d.join("cargo-zigbuild"))
            .find(|p| p.is_file())
            .map(|exe| Zigbuild { exe, bin: None })
    }

    /// Builds the library for the Rust target `triple` (with a glibc suffix for the Linux
    /// ones) in `profile`, with `env` set.
    fn build_lib(
        &self,
        root: &Path,
        profile: &str,
        triple: &str,
        env: Option<(&str, &str)>,
    ) -> Result<()> {
        let mut cmd = Command::new(&self.exe);
        if let Some(bin) = &self.bin {
            let mut paths = vec![bin.clone()];
            paths.extend(std::env::split_paths(
                &std::env::var_os("PATH").unwrap_or_default(),
            ));
            cmd.env("PATH", std::env::join_paths(paths)?);
        }
        if let Some((k, v)) = env {
            cmd.env(k, v);
        }
        build_lib(root, cmd, "zigbuild", profile, Some(triple))
    }
}

/// Why Rust's standard library for `target` is missing, if it is.
fn std_missing(target: &str) -> Option<String> {
    let rustc = std::env::var_os("RUSTC").unwrap_or_else(|| "rustc".into());
    let sysroot = Command::new(rustc)
        .args(["--print", "sysroot"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| PathBuf::from(String::from_utf8_lossy(&o.stdout).trim()));
    let has_std = sysroot.is_some_and(|s| s.join("lib/rustlib").join(target).is_dir());
    (!has_std)
        .then(|| format!("no Rust standard library for {target} (rustup target add {target})"))
}

/// Why the win64 binaries cannot be built here, if they cannot.
fn win64_missing() -> Option<String> {
    if let Some(why) = std_missing(WIN64_TARGET) {
        return Some(why);
    }
    let linker = Command::new(WIN64_LINKER).arg("--version").output();
    if !linker.is_ok_and(|o| o.status.success()) {
        return Some(format!(
            "no {WIN64_LINKER} linker (Debian: gcc-mingw-w64-x86-64)"
        ));
    }
    None
}

/// Why the binaries of the Rust `targets`, linked by cargo-zigbuild, cannot be built here, if
/// they cannot.
fn zig_target_missing(zig: Option<&Zigbuild>, targets: &[&str]) -> Option<String> {
    targets.iter().find_map(|t| std_missing(t)).or_else(|| {
        zig.is_none()
            .then(|| "no cargo-zigbuild to link them (scripts/cross-tools)".to_string())
    })
}

fn cargo() -> Command {
    Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()))
}

/// The folder under `target/` (or `target/<triple>/`) where cargo puts what `profile` builds.
fn profile_dir(profile: &str) -> &str {
    match profile {
        "dev" | "test" => "debug",
        "bench" => "release",
        other => other,
    }
}

/// Runs `cmd` (cargo, or cargo-zigbuild) as `<sub> --profile P -p fmu --lib [--target T]` in
/// the workspace.
fn build_lib(
    root: &Path,
    mut cmd: Command,
    sub: &str,
    profile: &str,
    target: Option<&str>,
) -> Result<()> {
    let mut args = vec![sub, "--profile", profile, "-p", "fmu", "--lib"];
    if let Some(t) = target {
        args.extend(["--target", t]);
    }
    let program = Path::new(cmd.get_program()).display().to_string();
    let status = cmd
        .args(&args)
        .current_dir(root)
        .status()
        .with_context(|| format!("cannot run {program}"))?;
    if !status.success() {
        bail!("{program} {} failed", args.join(" "));
    }
    Ok(())
}

/// Writes the FMU of `spec` to `out`: for the configuration `cfg`, with the reference results
/// of `root`'s fmu/reference when `cfg` is the default one.
fn write_fmu(
    spec: &ModelSpec,
    cfg: &Config,
    libs: &[(Platform, Vec<u8>)],
    root: &Path,
    out: &Path,
) -> Result<()> {
    let id = spec.model_identifier;
    let tool = format!("agvnav fmu {}", env!("CARGO_PKG_VERSION"));
    let mut files = vec![
        (
            "modelDescription.xml".to_string(),
            model_description(spec, &tool).into_bytes(),
        ),
        (
            format!("resources/{CONFIG_FILE}"),
            cfg.to_toml().into_bytes(),
        ),
        (
            "documentation/index.html".to_string(),
            documentation(spec).into_bytes(),
        ),
    ];
    for (platform, lib) in libs {
        files.push((platform.binary(id), lib.clone()));
    }
    let reference = root.join("fmu/reference");
    let references = if *cfg == Config::default() {
        vec![format!("{id}_ref.csv"), format!("{id}_in.csv")]
    } else {
        Vec::new()
    };
    for name in references {
        let path = reference.join(&name);
        if path.exists() {
            let data =
                std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
            files.push((format!("documentation/{name}"), data));
        }
    }
    zip_files(out, &files)
}

/// The connectors of component `element`: its outputs, and those of its inputs that `links`
/// drive. An input left out keeps its start value: an importer drives every input connector it
/// is given, from a connection or else from a default (fmpy's simulate_ssp sets 0 at every
/// step).
fn connectors(spec: &ModelSpec, element: &str, links: &[(&str, &str, &str, &str)]) -> String {
    let mut s = String::new();
    for v in spec.vars.iter().filter(|v| match v.causality {
        Causality::Parameter => false,
        Causality::Input => links
            .iter()
            .any(|&(_, _, b, bc)| b == element && bc == v.name),
        _ => true,
    }) {
        let kind = if v.causality == Causality::Input {
            "input"
        } else {
            "output"
        };
        let ty = match v.ty() {
            VarType::Real => "Real",
            VarType::Integer => "Integer",
            VarType::Boolean => "Boolean",
            VarType::String => "String",
        };
        s.push_str(&format!(
            "          <ssd:Connector name=\"{}\" kind=\"{kind}\"><ssc:{ty}/></ssd:Connector>\n",
            escape(&v.name)
        ));
    }
    s
}

/// The closed loop: the plant's believed pose, sonar ranges and goal into the navigator, the
/// navigator's wheel speeds into the plant. The navigator's `speed_limit`, an operator's
/// setting, is no connector of the system, so that it keeps its start value (no cap). The
/// default experiment carries the step in the annotation that Open Simulation Platform tools
/// read for their fixed-step master (without one, they have no master to run the system with);
/// other tools skip the annotation.
fn system_structure(nav: &ModelSpec, plant: &ModelSpec) -> Result<String> {
    let mut links: Vec<(&str, &str, &str, &str)> = Vec::new();
    for v in nav.driven_inputs() {
        if plant.by_name(&v.name).map(|p| p.causality) != Some(Causality::Output) {
            bail!("navigator input {} has no plant output", v.name);
        }
        links.push(("plant", &v.name, "navigator", &v.name));
    }
    for v in plant
        .vars
        .iter()
        .filter(|v| v.causality == Causality::Input)
    {
        if nav.by_name(&v.name).map(|p| p.causality) != Some(Causality::Output) {
            bail!("plant input {} has no navigator output", v.name);
        }
        links.push(("navigator", &v.name, "plant", &v.name));
    }
    let mut conns = String::new();
    for &(a, ac, b, bc) in &links {
        conns.push_str(&format!(
            "      <ssd:Connection startElement=\"{a}\" startConnector=\"{}\" endElement=\"{b}\" endConnector=\"{}\"/>\n",
            escape(ac),
            escape(bc)
        ));
    }
    Ok(format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" version="1.0" name="agv_closed_loop">
  <ssd:System name="closed_loop" description="the agvnav navigator driving the simulated AGV">
    <ssd:Elements>
      <ssd:Component name="plant" type="application/x-fmu-sharedlibrary" source="resources/agvplant.fmu">
        <ssd:Connectors>
{pc}        </ssd:Connectors>
      </ssd:Component>
      <ssd:Component name="navigator" type="application/x-fmu-sharedlibrary" source="resources/agvnav.fmu">
        <ssd:Connectors>
{nc}        </ssd:Connectors>
      </ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
{conns}    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="{stop:?}">
    <ssd:Annotations>
      <ssc:Annotation type="com.opensimulationplatform">
        <osp:Algorithm>
          <osp:FixedStepAlgorithm baseStepSize="{step:?}"/>
        </osp:Algorithm>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"#,
        pc = connectors(plant, "plant", &links),
        nc = connectors(nav, "navigator", &links),
        stop = nav.stop_time,
        step = nav.step_size,
    ))
}

/// The navigator's configuration in the robot's configuration file `text`: all of it but the
/// `[runtime]` table, which is the robot binary's (its links, rates and failsafes).
fn navigator_config(text: &str) -> Result<Config> {
    // The document itself, so that an error names the line of the file.
    let mut root = toml::de::DeTable::parse(text)
        .map_err(|e| anyhow::anyhow!(models::config::toml_error(e, text)))?;
    if root.get_mut().remove("runtime").is_some() {
        say!("the configuration's [runtime] table is the robot binary's: left out of the FMUs");
    }
    Ok(Config::from_document(root, text)?)
}

/// The value after a flag: the next argument, unless it is missing, empty or another flag
/// (then `missing` is the error).
fn flag_value(args: &mut impl Iterator<Item = String>, missing: &'static str) -> Result<String> {
    args.next()
        .filter(|v| !v.is_empty() && !v.starts_with('-'))
        .context(missing)
}

/// The error of a run as `robot` and `ground` show theirs: one `error:` line with its causes,
/// never a backtrace (which `RUST_BACKTRACE` would add to an error returned from `main`).
fn main() -> std::process::ExitCode {
    match package() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn package() -> Result<()> {
    let mut build = true;
    let mut required: Option<Vec<Platform>> = None;
    let mut profile = "release".to_string();
    let mut out_dir: Option<PathBuf> = None;
    let mut cfg = Config::default();
    let mut args = std::env::args().skip(1);
    let usage = format!(
        "usage: fmu [--no-build] [--platforms {}] [--profile NAME] [--out DIR] [--config FILE]",
        Platform::names(",")
    );
    while let Some(a) = args.next() {
        match a.as_str() {
            "--help" | "-h" => {
                say!(
                    "{usage}\n\nBuilds the FMU library (cargo build --profile NAME, release by \
                     default) for each platform and writes agvnav.fmu, agvplant.fmu, \
                     agvpass.fmu and agv_closed_loop.ssp to DIR (default target/fmu), for the \
                     robot of the configuration FILE (default: the built-in one, as `robot \
                     config` prints it): its sonars and the parameters' start values."
                );
                return Ok(());
            }
            "--no-build" => build = false,
            "--profile" => {
                profile = flag_value(
                    &mut args,
                    "--profile needs a cargo profile's name, e.g. release",
                )?;
            }
            "--out" => {
                let dir = flag_value(&mut args, "--out needs a folder, e.g. target/fmu")?;
                out_dir = Some(PathBuf::from(dir));
            }
            "--config" => {
                let file = flag_value(&mut args, "--config needs a configuration file")?;
                let path = Path::new(&file);
                let text = agvfmu::runtime::read_text_file(path, "configuration file")
                    .map_err(anyhow::Error::msg)?;
                cfg = navigator_config(&text)
                    .with_context(|| format!("in configuration file {}", path.display()))?;
            }
            "--platforms" => {
                let list = args
                    .next()
                    .context("--platforms needs a list, e.g. linux64,win64")?;
                let platforms = list
                    .split(',')
                    .map(Platform::parse)
                    .collect::<Result<Vec<_>>>()?;
                required = Some(platforms);
            }
            _ => bail!("unknown argument {a:?}; {usage}"),
        }
    }
    let root = workspace_root();
    let target = target_dir(&root);
    let zig = Zigbuild::find(&target);
    let wanted = |p: Platform| required.as_ref().is_none_or(|r| r.contains(&p));
    // A wanted cross platform is built where it can be; one that is required must be. (The
    // probes run only for wanted platforms.)
    let buildable = |p: Platform, missing: Option<String>| -> Result<bool> {
        match missing {
            None => Ok(true),
            Some(why) if required.is_some() => {
                bail!("{} binaries cannot be built here: {why}", p.name())
            }
            Some(why) => {
                say!("{} binaries left out: {why}", p.name());
                Ok(false)
            }
        }
    };
    let win64 = wanted(Platform::Win64) && buildable(Platform::Win64, win64_missing())?;
    let aarch64 = wanted(Platform::Aarch64Linux)
        && buildable(
            Platform::Aarch64Linux,
            zig_target_missing(zig.as_ref(), &[AARCH64_TARGET]),
        )?;
    let darwin = wanted(Platform::Darwin64)
        && buildable(
            Platform::Darwin64,
            zig_target_missing(zig.as_ref(), &DARWIN_SLICES),
        )?;
    let linux64 = wanted(Platform::Linux64);
    if !(linux64 || win64 || aarch64 || darwin) {
        bail!("--platforms names no platform");
    }
    // Each platform's library, as cargo leaves it.
    let dir = profile_dir(&profile);
    let mut built = Vec::new();
    if linux64 {
        // Linked against the glibc baseline where cargo-zigbuild is at hand, else this
        // machine's build, which needs a glibc as new as this machine's.
        let baseline = target.join(LINUX64_TARGET).join(dir).join("libagvfmu.so");
        let mut lib = target.join(dir).join("libagvfmu.so");
        if build {
            match &zig {
                Some(zig) => {
                    let triple = format!("{LINUX64_TARGET}.{GLIBC_BASELINE}");
                    zig.build_lib(&root, &profile, &triple, None)?;
                    lib = baseline;
                }
                None => {
                    build_lib(&root, cargo(), "build", &profile, None)?;
                    say!(
                        "linux64 binaries linked against this machine's glibc, and need one as \
                         new: no cargo-zigbuild for a glibc {GLIBC_BASELINE} baseline \
                         (scripts/cross-tools)"
                    );
                }
            }
        } else if baseline.is_file() {
            lib = baseline;
        }
        built.push((Platform::Linux64, lib));
    }
    if win64 {
        if build {
            build_lib(&root, cargo(), "build", &profile, Some(WIN64_TARGET))?;
        }
        built.push((
            Platform::Win64,
            target.join(WIN64_TARGET).join(dir).join("agvfmu.dll"),
        ));
    }
    if aarch64 {
        if build {
            // `zig_target_missing` found it.
            let zig = zig.as_ref().context("no cargo-zigbuild")?;
            let triple = format!("{AARCH64_TARGET}.{GLIBC_BASELINE}");
            zig.build_lib(&root, &profile, &triple, None)?;
        }
        built.push((
            Platform::Aarch64Linux,
            target.join(AARCH64_TARGET).join(dir).join("libagvfmu.so"),
        ));
    }
    if darwin {
        if build {
            say!(
                "darwin64: rustc's warnings that xcrun finds no macOS SDK do not matter here: \
                 zig links against its own copy of macOS's system library"
            );
            let zig = zig.as_ref().context("no cargo-zigbuild")?;
            let macos = ("MACOSX_DEPLOYMENT_TARGET", MACOS_BASELINE);
            zig.build_lib(&root, &profile, DARWIN_TARGET, Some(macos))?;
        }
        built.push((
            Platform::Darwin64,
            target.join(DARWIN_TARGET).join(dir).join("libagvfmu.dylib"),
        ));
    }
    let mut libs = Vec::new();
    for (p, path) in built {
        let lib = std::fs::read(&path)
            .with_context(|| format!("cannot read {} (build it first)", path.display()))?;
        libs.push((p, lib));
    }
    let out = out_dir.unwrap_or_else(|| target.join("fmu"));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let [nav, plant, pass] = specs_for(&cfg);
    let names: Vec<&str> = libs.iter().map(|(p, _)| p.name()).collect();
    for spec in [&nav, &plant, &pass] {
        let path = out.join(format!("{}.fmu", spec.model_identifier));
        write_fmu(spec, &cfg, &libs, &root, &path)?;
        say!("wrote {} ({})", path.display(), names.join(", "));
    }
    let ssp = out.join("agv_closed_loop.ssp");
    let mut files = vec![(
        "SystemStructure.ssd".to_string(),
        system_structure(&nav, &plant)?.into_bytes(),
    )];
    for spec in [&plant, &nav] {
        let name = format!("{}.fmu", spec.model_identifier);
        files.push((format!("resources/{name}"), std::fs::read(out.join(&name))?));
    }
    zip_files(&ssp, &files)?;
    say!("wrote {}", ssp.display());
    Ok(())
}
