//! The node's logs on `/rosout` as well as stderr: a `tracing` layer that copies every event the
//! log filter lets through (from apc_rl itself, not from the DDS stack) into an
//! rcl_interfaces/Log on ros2-client's `/rosout` writer, named as rcl names a node's logger
//! (`apc`, `robot1.apc`), so `ros2 topic echo /rosout` and rqt_console show them.
//!
//! The layer is installed once with the process's logging ([`layer`]) and stays silent until a
//! node attaches its writer ([`attach`]); [`detach`] before the node is dropped.

use ros2_client::Publisher;
use ros2_client::log::Log;
use std::sync::{Arc, Mutex, OnceLock};
use tracing::field::{Field, Visit};
use tracing_subscriber::layer::Context;

struct Sink {
    writer: Arc<Option<Publisher<Log>>>,
    name: String,
}

fn sink() -> &'static Mutex<Option<Sink>> {
    static SINK: OnceLock<Mutex<Option<Sink>>> = OnceLock::new();
    SINK.get_or_init(|| Mutex::new(None))
}

thread_local! {
    /// Set while an event is being written, so that a log from inside the DDS write is not
    /// copied again.
    static WRITING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// rcl's logger name of node `fqn`: `/robot1/apc` is `robot1.apc`.
pub fn logger_name(fqn: &str) -> String {
    fqn.trim_start_matches('/').replace('/', ".")
}

/// From now on, events go to `writer` (ros2-client's `/rosout` writer of the node) as `name`.
pub fn attach(writer: Arc<Option<Publisher<Log>>>, name: String) {
    if let Ok(mut s) = sink().lock() {
        *s = Some(Sink { writer, name });
    }
}

/// Stops copying events (the node is going away).
pub fn detach() {
    if let Ok(mut s) = sink().lock() {
        *s = None;
    }
}

/// The layer to install with the process's `tracing` subscriber.
pub fn layer() -> RosoutLayer {
    RosoutLayer
}

/// See the module documentation.
pub struct RosoutLayer;

struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        } else {
            self.0.push_str(&format!(" {}={value:?}", field.name()));
        }
    }

    fn record_str(&mut self, field: &Field, value: &str) {
        if field.name() == "message" {
            self.0 = value.to_string();
        } else {
            self.0.push_str(&format!(" {}={value}", field.name()));
        }
    }
}

impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for RosoutLayer {
    fn on_event(&self, event: &tracing::Event<'_>, _ctx: Context<'_, S>) {
        let meta = event.metadata();
        if !meta.target().starts_with("apc") || WRITING.with(std::cell::Cell::get) {
            return;
        }
        let Ok(guard) = sink().try_lock() else {
            return;
        };
        let Some(s) = guard.as_ref() else { return };
        let Some(writer) = s.writer.as_ref() else {
            return;
        };
        let mut msg = Message(String::new());
        event.record(&mut msg);
        let level = match *meta.level() {
            tracing::Level::ERROR => Log::ERROR,
            tracing::Level::WARN => Log::WARN,
            tracing::Level::INFO => Log::INFO,
            _ => Log::DEBUG,
        };
        WRITING.with(|w| w.set(true));
        // A failed write is dropped: logging about it would come straight back here.
        let _ = writer.publish(Log {
            stamp: ros2_client::builtin_interfaces::Time::now(),
            level,
            name: s.name.clone(),
            msg: msg.0,
            file: meta.file().unwrap_or_default().into(),
            function: meta.module_path().unwrap_or_default().into(),
            line: meta.line().unwrap_or(0),
        });
        WRITING.with(|w| w.set(false));
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn logger_names_follow_rcl() {
        assert_eq!(super::logger_name("/apc"), "apc");
        assert_eq!(super::logger_name("/robot1/learner"), "robot1.learner");
    }
}
