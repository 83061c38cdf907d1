//! Finding and starting CPython: the venv (`USN_PYTHON_VENV`, then `VIRTUAL_ENV`, then
//! `./.venv`), its version check, and the one message for a missing package.
//!
//! pyo3's own initialisation ignores `VIRTUAL_ENV`, so a gymnasium installed in a venv would not
//! be found: CPython is started here instead, with `executable` set to `<venv>/bin/python`, from
//! which CPython finds `pyvenv.cfg` and the venv's `site-packages`.

use pyo3::prelude::*;
use std::ffi::CString;
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// `major.minor` of the CPython this build links (from the build script).
pub const LINKED_PYTHON: &str = env!("USN_GYM_LINKED_PYTHON");

/// The command that installs what the bridge needs, from the repository root.
pub const FIX_COMMAND: &str = ".venv/bin/pip install -r requirements.txt";

/// Where the venv came from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Venv {
    /// The venv's directory.
    pub dir: PathBuf,
    /// `USN_PYTHON_VENV`, `VIRTUAL_ENV` or `./.venv`.
    pub source: &'static str,
}

/// The running interpreter, for messages.
#[derive(Debug, Clone)]
pub struct PythonInfo {
    /// The venv it runs in, if any.
    pub venv: Option<Venv>,
    /// `sys.executable` and `sys.version`, e.g. `/x/.venv/bin/python (3.11.7)`.
    pub description: String,
}

impl PythonInfo {
    /// The command that installs the requirements into the Python in use.
    pub fn fix_command(&self) -> String {
        match &self.venv {
            Some(v) if v.source == "./.venv" => FIX_COMMAND.to_string(),
            Some(v) => format!("{}/bin/pip install -r requirements.txt", v.dir.display()),
            None => format!("python3 -m venv .venv && {FIX_COMMAND}"),
        }
    }
}

/// The message for a Python package the bridge needs and cannot import.
pub fn missing_package_message(package: &str, info: &PythonInfo, detail: &str) -> String {
    let venv = match &info.venv {
        Some(v) => format!("venv {} from {}", v.dir.display(), v.source),
        None => "no venv: set USN_PYTHON_VENV or VIRTUAL_ENV, or create ./.venv".to_string(),
    };
    format!(
        "the gymnasium bridge needs the Python package `{package}`, which is not installed in \
         the Python it uses, {} ({venv}); install it from the repository root with `{}` \
         (Python said: {detail})",
        info.description,
        info.fix_command()
    )
}

/// The venv to use: `USN_PYTHON_VENV`, then `VIRTUAL_ENV`, then `./.venv` if it exists.
pub fn find_venv() -> Result<Option<Venv>, String> {
    for var in ["USN_PYTHON_VENV", "VIRTUAL_ENV"] {
        if let Some(dir) = std::env::var_os(var).filter(|v| !v.is_empty()) {
            let dir = PathBuf::from(dir);
            if !dir.join("pyvenv.cfg").is_file() {
                return Err(format!(
                    "{var}={} is not a Python venv (no pyvenv.cfg); create it with \
                     `python3 -m venv {0} && {0}/bin/pip install -r requirements.txt`",
                    dir.display()
                ));
            }
            return Ok(Some(Venv { dir, source: var }));
        }
    }
    let local = Path::new(".venv");
    if local.join("pyvenv.cfg").is_file() {
        let dir = std::path::absolute(local).map_err(|e| format!(".venv: {e}"))?;
        return Ok(Some(Venv {
            dir,
            source: "./.venv",
        }));
    }
    Ok(None)
}

/// `major.minor` of a venv's Python, from its `pyvenv.cfg` (`version` or `version_info`).
pub fn venv_version(dir: &Path) -> Result<String, String> {
    let cfg_path = dir.join("pyvenv.cfg");
    let cfg = std::fs::read_to_string(&cfg_path)
        .map_err(|e| format!("cannot read {}: {e}", cfg_path.display()))?;
    for line in cfg.lines() {
        if let Some((k, v)) = line.split_once('=') {
            if matches!(k.trim(), "version" | "version_info") {
                let mut parts = v.trim().split('.');
                if let (Some(a), Some(b)) = (parts.next(), parts.next()) {
                    return Ok(format!("{a}.{b}"));
                }
            }
        }
    }
    Err(format!("{} has no `version` line", cfg_path.display()))
}

static PYTHON: OnceLock<Result<PythonInfo, String>> = OnceLock::new();

/// Start CPython once per process (in the venv, if one is found), or the reason it cannot be.
pub fn python() -> Result<&'static PythonInfo, String> {
    PYTHON.get_or_init(start).as_ref().map_err(Clone::clone)
}

fn start() -> Result<PythonInfo, String> {
    let venv = find_venv()?;
    if let Some(v) = &venv {
        let version = venv_version(&v.dir)?;
        if version != LINKED_PYTHON {
            return Err(format!(
                "the venv {} (from {}) is Python {version}, but usn was built against Python \
                 {LINKED_PYTHON}; recreate the venv with Python {LINKED_PYTHON} \
                 (`python{LINKED_PYTHON} -m venv {} && {}/bin/pip install -r requirements.txt`) \
                 or rebuild usn with PYO3_PYTHON pointing at the venv's python",
                v.dir.display(),
                v.source,
                v.dir.display(),
                v.dir.display()
            ));
        }
    }
    // SAFETY: called once (OnceLock); the config is initialised by CPython before use and
    // cleared after; the GIL taken by initialisation is released at the end.
    unsafe {
        if pyo3::ffi::Py_IsInitialized() == 0 {
            init_cpython(venv.as_ref().map(|v| v.dir.join("bin/python")))?;
        }
    }
    Python::attach(|py| -> PyResult<PythonInfo> {
        let sys = py.import("sys")?;
        let exe: String = sys.getattr("executable")?.extract()?;
        let version: String = sys.getattr("version")?.extract()?;
        let version = version.split_whitespace().next().unwrap_or("").to_string();
        Ok(PythonInfo {
            venv: venv.clone(),
            description: format!("{exe} (Python {version})"),
        })
    })
    .map_err(|e| format!("Python started but cannot be queried: {e}"))
}

unsafe fn init_cpython(executable: Option<PathBuf>) -> Result<(), String> {
    use pyo3::ffi;
    let mut config = std::mem::MaybeUninit::<ffi::PyConfig>::zeroed();
    unsafe { ffi::PyConfig_InitPythonConfig(config.as_mut_ptr()) };
    let config = config.as_mut_ptr();
    let fail = |status: ffi::PyStatus, what: &str| {
        let msg = if status.err_msg.is_null() {
            "unknown error".to_string()
        } else {
            unsafe { std::ffi::CStr::from_ptr(status.err_msg) }
                .to_string_lossy()
                .into_owned()
        };
        format!("cannot start Python ({what}): {msg}")
    };
    unsafe {
        (*config).install_signal_handlers = 0;
        if let Some(exe) = &executable {
            let c = CString::new(exe.as_os_str().as_bytes()).map_err(|e| e.to_string())?;
            for field in [
                std::ptr::addr_of_mut!((*config).executable),
                std::ptr::addr_of_mut!((*config).program_name),
            ] {
                let status = ffi::PyConfig_SetBytesString(config, field, c.as_ptr());
                if ffi::PyStatus_Exception(status) != 0 {
                    ffi::PyConfig_Clear(config);
                    return Err(fail(status, "setting the executable"));
                }
            }
        }
        let status = ffi::Py_InitializeFromConfig(config);
        ffi::PyConfig_Clear(config);
        if ffi::PyStatus_Exception(status) != 0 {
            return Err(fail(status, "Py_InitializeFromConfig"));
        }
        // Initialisation leaves this thread holding the GIL; release it for `Python::attach`.
        ffi::PyEval_SaveThread();
    }
    Ok(())
}

thread_local! {
    static THREAD_STATE: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// [`Python::attach`], keeping this thread's Python thread state alive between calls.
///
/// `Python::attach` on a thread that has no thread state creates one and deletes it again when it
/// detaches; per environment step that costs more than the step itself (measured: 0.64× the
/// pure-Python step rate). So each thread gets one thread state, created on its first call and
/// kept (a few hundred bytes per thread, never freed; the interpreter is never finalised).
/// Python must be started ([`python`]).
pub fn attach<F, R>(f: F) -> R
where
    F: for<'py> FnOnce(Python<'py>) -> R,
{
    THREAD_STATE.with(|kept| {
        if !kept.get() {
            // SAFETY: Python is initialised (callers hold a `PythonInfo`); the thread state is
            // made only when this thread does not hold the GIL (not inside an `attach`), and
            // the GIL that `PyGILState_Ensure` takes is released at once.
            unsafe {
                if pyo3::ffi::PyGILState_Check() == 0 {
                    pyo3::ffi::PyGILState_Ensure();
                    pyo3::ffi::PyEval_SaveThread();
                    kept.set(true);
                }
            }
        }
    });
    Python::attach(f)
}

/// Import `module`; a missing module (it or one it imports) becomes [`missing_package_message`].
pub fn import<'py>(
    py: Python<'py>,
    info: &PythonInfo,
    module: &str,
) -> Result<Bound<'py, PyModule>, String> {
    py.import(module)
        .map_err(|e| match missing_package_in(py, &e) {
            Some((package, detail)) => missing_package_message(&package, info, &detail),
            None => format!("importing `{module}` failed: {e}"),
        })
}

/// A missing package behind a Python error (a `ModuleNotFoundError` anywhere in its cause chain,
/// or gymnasium's `DependencyNotInstalled`), as `(package, detail)`.
pub fn missing_package_in(py: Python<'_>, err: &PyErr) -> Option<(String, String)> {
    let mut cur = Some(err.clone_ref(py));
    let dependency = err
        .get_type(py)
        .name()
        .map(|n| n == "DependencyNotInstalled")
        .unwrap_or(false);
    while let Some(e) = cur {
        if e.is_instance_of::<pyo3::exceptions::PyImportError>(py) {
            let name: Option<String> = e
                .value(py)
                .getattr("name")
                .ok()
                .and_then(|n| n.extract().ok());
            if let Some(name) = name {
                let root = name.split('.').next().unwrap_or(&name);
                let package = match root {
                    "Box2D" => "Box2D (gymnasium[box2d])".to_string(),
                    "ale_py" => "ale-py".to_string(),
                    "cv2" => "opencv-python-headless".to_string(),
                    other => other.to_string(),
                };
                return Some((package, err.to_string()));
            }
        }
        cur = e.cause(py);
    }
    dependency.then(|| ("a gymnasium extra".to_string(), err.to_string()))
}
