//! A live drag's events as the studio streams them to a page: the newest one in a
//! watch (a slow page skips surfaces, it never queues them), each a JSON header and
//! a binary payload, sent as the binary stream's messages or as server-sent events
//! (docs/studio.md, "Frames").

use idrag_app::live::LiveControl;
use std::sync::Arc;

/// A live drag as the server holds it: the control the page's requests write, and
/// the newest event for the page's stream (a watch: a slow page skips surfaces, it
/// never queues them).
pub struct LiveChannel {
    pub control: LiveControl,
    pub events: tokio::sync::watch::Sender<Option<Arc<LiveEvent>>>,
    /// The token of the page's mesh the drag starts from (its mesh event is
    /// version 0), if it starts from one.
    pub page_mesh: Option<u64>,
}

/// One event of a live stream: its name (`surface`, `end`), its JSON header and
/// its binary payload (a surface's mesh, offsets or PNG; empty for `end`).
#[derive(Clone, Debug)]
pub struct LiveEvent {
    pub name: &'static str,
    pub header: Arc<serde_json::Map<String, serde_json::Value>>,
    pub payload: Arc<Vec<u8>>,
    /// The job's last event (its final surface, or how it ended): the stream ends
    /// after it.
    pub last: bool,
    /// The mesh this surface is drawn on: a mesh frame's own version, or, for an
    /// offsets frame, the mesh frame it moves (which a stream that has not
    /// delivered it sends first: the stream keeps only the newest event, so a slow
    /// reader would otherwise get offsets for a mesh it never saw).
    pub mesh: Option<MeshRef>,
}

/// The mesh frame a surface event is drawn on.
#[derive(Clone, Debug)]
pub enum MeshRef {
    /// This event is the mesh frame of this version.
    Is(u64),
    /// This event moves the vertices of this mesh frame.
    Moves(Arc<LiveEvent>),
}

/// The binary stream's next whole message, taken off the front of `buffer`: its
/// JSON header (`Null` if it is not JSON) and payload, or `None` while `buffer`
/// holds only part of one (the reader of [`LiveEvent::binary`]'s messages).
pub fn take_message(buffer: &mut Vec<u8>) -> Option<(serde_json::Value, Vec<u8>)> {
    let word = |at: usize| {
        let bytes = buffer.get(at..at + 4)?;
        Some(u32::from_le_bytes(bytes.try_into().ok()?) as usize)
    };
    let h = word(0)?;
    let p = word(4 + h)?;
    if buffer.len() < 8 + h + p {
        return None;
    }
    let header = serde_json::from_slice(&buffer[4..4 + h]).unwrap_or_default();
    let payload = buffer[8 + h..8 + h + p].to_vec();
    buffer.drain(..8 + h + p);
    Some((header, payload))
}

impl LiveEvent {
    /// The server-sent event's JSON: the header with the payload in base64 as
    /// `data` (what an `EventSource` reads).
    pub fn sse_data(&self) -> String {
        let mut header = (*self.header).clone();
        if !self.payload.is_empty() {
            use base64::Engine;
            let data = base64::engine::general_purpose::STANDARD.encode(self.payload.as_slice());
            header.insert("data".into(), data.into());
        }
        serde_json::Value::Object(header).to_string()
    }

    /// The binary stream's message: `u32` header length, the JSON header with the
    /// event's name as `event`, `u32` payload length, the payload (little-endian).
    pub fn binary(&self) -> Vec<u8> {
        let mut header = (*self.header).clone();
        header.insert("event".into(), self.name.into());
        let header = serde_json::Value::Object(header).to_string();
        let mut out = Vec::with_capacity(8 + header.len() + self.payload.len());
        out.extend_from_slice(&(header.len() as u32).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(&(self.payload.len() as u32).to_le_bytes());
        out.extend_from_slice(&self.payload);
        out
    }

    /// The version of the mesh this event is drawn on, if any.
    pub fn mesh_version(&self) -> Option<u64> {
        match &self.mesh {
            Some(MeshRef::Is(v)) => Some(*v),
            Some(MeshRef::Moves(m)) => m.mesh_version(),
            None => None,
        }
    }

    /// The events a stream that last delivered the mesh frame `delivered` sends for
    /// this one: the mesh frame it moves first when that is another.
    pub fn drawable_after(self: &Arc<Self>, delivered: Option<u64>) -> Vec<Arc<LiveEvent>> {
        match &self.mesh {
            Some(MeshRef::Moves(m)) if m.mesh_version() != delivered => {
                vec![m.clone(), self.clone()]
            }
            _ => vec![self.clone()],
        }
    }
}
