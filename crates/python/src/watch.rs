//! A long call's link back to Python. The call runs with the GIL released, so other
//! Python threads run meanwhile; at each step the library reports, the watch takes
//! the GIL for a moment to run Python's signal handlers and the progress callback.
//! A Ctrl-C (`KeyboardInterrupt`) or an exception the callback raises sets the stop
//! flag the library reads between steps (an edit's iteration, a training epoch, a
//! dataset's shape); the exception is raised once the call has returned, so what it
//! wrote is whole: a stopped training has a checkpoint to resume from, a stopped
//! `gen` a manifest a rerun continues.

use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

pub struct Watch {
    callback: Option<Py<PyAny>>,
    pub stop: Arc<AtomicBool>,
    raised: Mutex<Option<PyErr>>,
}

impl Watch {
    /// A watch that calls `callback`: refused with a `TypeError` before any work
    /// when it cannot be called.
    pub fn new(py: Python<'_>, callback: Option<Py<PyAny>>) -> PyResult<Watch> {
        if let Some(cb) = &callback
            && !cb.bind(py).is_callable()
        {
            return Err(PyTypeError::new_err(format!(
                "progress must be callable (a function that takes a dict), not {}",
                cb.bind(py).repr()?
            )));
        }
        Ok(Watch {
            callback,
            stop: Arc::default(),
            raised: Mutex::new(None),
        })
    }

    /// True once Ctrl-C or the callback stopped the call.
    pub fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// Tells the callback of an event, a dict that `fill` writes (`stage` names it);
    /// notices Ctrl-C. After a stop nothing more is told.
    pub fn tell(&self, stage: &str, fill: impl FnOnce(&Bound<'_, PyDict>) -> PyResult<()>) {
        if self.stopped() {
            return;
        }
        let outcome = Python::attach(|py| -> PyResult<()> {
            py.check_signals()?;
            if let Some(cb) = &self.callback {
                let event = PyDict::new(py);
                event.set_item("stage", stage)?;
                fill(&event)?;
                cb.call1(py, (event,))?;
            }
            Ok(())
        });
        if let Err(e) = outcome {
            self.stop.store(true, Ordering::Relaxed);
            *self.raised.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
        }
    }

    /// Tells the callback of a library event as its JSON form says it (a dict
    /// whose `stage` is the event's name).
    pub fn tell_event(&self, event: &impl serde::Serialize) {
        let Ok(value) = serde_json::to_value(event) else {
            return;
        };
        let stage = value["stage"].as_str().unwrap_or("");
        self.tell(stage, |d| {
            let fields = crate::model::to_python(d.py(), &value)?;
            for (k, v) in fields.bind(d.py()).cast::<PyDict>()?.iter() {
                d.set_item(k, v)?;
            }
            Ok(())
        });
    }

    /// The call's result, or the exception that stopped it (which comes first: a
    /// call that stopped early may have returned a partial result).
    pub fn finish<T>(&self, py: Python<'_>, result: PyResult<T>) -> PyResult<T> {
        let raised = self.raised.lock().unwrap_or_else(|p| p.into_inner()).take();
        match raised {
            Some(e) => Err(e),
            None => {
                // A Ctrl-C during a call that had no step to notice it at.
                py.check_signals()?;
                result
            }
        }
    }
}
