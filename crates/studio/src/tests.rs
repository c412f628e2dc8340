//! The API, driven in-process through the router (no sockets), on a procedural
//! circle and sphere whose edits have known answers.

use crate::surface::FrameBase;
use crate::{ModelDocument, Studio};
use axum::body::{Body, to_bytes};
use axum::http::{Method, Request, StatusCode};
use idrag_app::ModelSource;
use idrag_drag::EditSpec;
use idrag_field::ProceduralField;
use serde_json::{Value, json};
use std::sync::Arc;
use tower::ServiceExt;

/// A built-in model at parameter overrides, opened as `idrag studio` opens it.
fn studio(name: &str, overrides: &[(&str, f64)]) -> Studio {
    let source = ModelSource {
        model: name.into(),
        params: overrides.iter().map(|(k, v)| format!("{k}={v}")).collect(),
        ..Default::default()
    };
    Studio::new(Arc::new(ModelDocument::open(&source).unwrap()))
}

struct Reply {
    status: StatusCode,
    content_type: String,
    /// `GET mesh`'s name for the mesh it sent (`x-idrag-mesh`).
    mesh_token: Option<String>,
    body: Vec<u8>,
}

impl Reply {
    fn json(&self) -> Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&self.body)))
    }
    fn error(&self) -> String {
        self.json()["error"].as_str().unwrap_or("").to_string()
    }
}

async fn call(st: &Studio, method: Method, uri: &str, body: Option<&str>) -> Reply {
    let post = method == Method::POST;
    let mut req = Request::builder().method(method).uri(uri);
    if body.is_some() || post {
        req = req.header("content-type", "application/json");
    }
    let req = req
        .body(body.map_or(Body::empty(), |b| Body::from(b.to_string())))
        .unwrap();
    let resp = st.router().oneshot(req).await.unwrap();
    let status = resp.status();
    let content_type = resp
        .headers()
        .get("content-type")
        .map(|v| v.to_str().unwrap().to_string())
        .unwrap_or_default();
    let mesh_token = resp
        .headers()
        .get(crate::api::MESH_TOKEN)
        .map(|v| v.to_str().unwrap().to_string());
    let body = to_bytes(resp.into_body(), 1 << 26).await.unwrap().to_vec();
    Reply {
        status,
        content_type,
        mesh_token,
        body,
    }
}

/// A call on session `id`'s `path` (`edit`, `export/shape.obj`).
async fn call_on(st: &Studio, method: Method, id: &str, path: &str, body: Option<&str>) -> Reply {
    call(st, method, &format!("/api/sessions/{id}/{path}"), body).await
}

async fn post(st: &Studio, uri: &str, body: Option<&str>) -> Reply {
    call(st, Method::POST, uri, body).await
}

async fn get(st: &Studio, uri: &str) -> Reply {
    call(st, Method::GET, uri, None).await
}

/// `POST /api/sessions/{id}/{path}`, with `body` (`None`: an empty one).
async fn post_on(st: &Studio, id: &str, path: &str, body: Option<&str>) -> Reply {
    post(st, &format!("/api/sessions/{id}/{path}"), body).await
}

async fn get_on(st: &Studio, id: &str, path: &str) -> Reply {
    call_on(st, Method::GET, id, path, None).await
}

async fn delete_on(st: &Studio, id: &str, path: &str) -> Reply {
    call_on(st, Method::DELETE, id, path, None).await
}

async fn session(st: &Studio) -> String {
    let r = post(st, "/api/sessions", None).await;
    assert_eq!(r.status, StatusCode::OK);
    r.json()["session"].as_str().unwrap().to_string()
}

/// Polls the session's job until it leaves `running`.
async fn wait(st: &Studio, id: &str) -> Value {
    for _ in 0..2000 {
        let j = get(st, &format!("/api/sessions/{id}/job")).await.json();
        if j["state"] != "running" {
            return j;
        }
        tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    }
    panic!("the job did not finish in 10 s");
}

fn drag(source: [f64; 2], target: [f64; 2], iterations: usize) -> String {
    json!({"spec": {
        "constraints": [{"kind": "drag", "source": source, "target": target,
                         "terms": {"curvature": 0.01}}],
        "solver": {"method": "adam", "iterations": iterations, "learning_rate": 0.005}
    }})
    .to_string()
}

#[tokio::test]
async fn the_page_and_its_assets_are_served() {
    let st = studio("circle", &[]);
    let page = get(&st, "/").await;
    assert_eq!(page.status, StatusCode::OK);
    assert!(page.content_type.starts_with("text/html"));
    assert!(String::from_utf8_lossy(&page.body).contains("app.js"));
    let js = get(&st, "/app.js").await;
    assert_eq!(js.content_type, "text/javascript");
    let m = get(&st, "/api/model").await.json();
    assert_eq!(m["dim"], 2);
    assert_eq!(m["kind"], "procedural");
    assert_eq!(m["parameter_names"], json!(["radius", "cx", "cy"]));
    assert!(m["title"].as_str().unwrap().starts_with("circle"), "{m}");
    let missing = get(&st, "/nothing").await;
    assert_eq!(missing.status, StatusCode::NOT_FOUND);
    assert!(missing.error().contains("no such page"));
}

#[tokio::test]
async fn a_click_snaps_a_drag_edits_and_the_history_undoes_and_exports() {
    let st = studio("circle", &[("radius", 0.3)]);
    let id = session(&st).await;
    // A click 0.05 outside the circle snaps onto it.
    let p = post_on(&st, &id, "pick", Some(r#"{"point": [0.35, 0.0]}"#)).await;
    assert_eq!(p.status, StatusCode::OK, "{}", p.error());
    let p = p.json();
    assert!((p["point"][0].as_f64().unwrap() - 0.3).abs() < 1e-5, "{p}");
    assert!((p["normal"][0].as_f64().unwrap() - 1.0).abs() < 1e-3);
    let far = post_on(&st, &id, "pick", Some(r#"{"point": [0.9, 0.9]}"#)).await;
    assert_eq!(far.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(far.error().contains("no surface there"));

    // Drag the rightmost point out by 0.1, with its baseline.
    let mut body: Value = serde_json::from_str(&drag([0.3, 0.0], [0.4, 0.0], 400)).unwrap();
    body["with_baseline"] = json!(true);
    let r = post_on(&st, &id, "edit", Some(&body.to_string())).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.error());
    let j = wait(&st, &id).await;
    assert_eq!(j["state"], "done", "{j}");
    let s = get(&st, &format!("/api/sessions/{id}")).await.json();
    let theta: Vec<f64> = serde_json::from_value(s["theta"].clone()).unwrap();
    // The target is on the new circle: |q − c| = r.
    let on = ((0.4 - theta[1]).hypot(theta[2]) - theta[0]).abs();
    assert!(on < 2e-3, "target off the edited circle by {on}: {theta:?}");
    assert_eq!(
        s["edit"]["report"]["theta"], s["theta"],
        "the report is the shape shown"
    );
    assert_eq!(s["parameters"][0]["name"], "radius");
    assert_eq!(s["parameters"][0]["opened"], 0.3);
    assert!(s["edit"]["baseline"]["baseline"].as_bool().unwrap());
    assert_eq!(s["can_undo"], true);

    // The three views: current, before, baseline; PNG of the asked size.
    for v in ["current", "before", "baseline"] {
        let img = get(&st, &format!("/api/sessions/{id}/view?size=64&variant={v}")).await;
        assert_eq!(img.status, StatusCode::OK);
        assert_eq!(img.content_type, "image/png");
        let decoded = image::load_from_memory(&img.body).unwrap();
        assert_eq!((decoded.width(), decoded.height()), (64, 64));
    }
    // The current view differs from the one before the edit.
    let a = get_on(&st, &id, "view?size=64").await;
    let b = get_on(&st, &id, "view?size=64&variant=before").await;
    assert_ne!(a.body, b.body);

    // Export: the edit file carries where it started and parses as an edit file.
    let e = get_on(&st, &id, "export/edit.json").await;
    assert_eq!(e.status, StatusCode::OK);
    let spec = EditSpec::from_json(std::str::from_utf8(&e.body).unwrap()).unwrap();
    assert_eq!(
        spec.start,
        Some(idrag_drag::Start::Params {
            params: [("cx", 0.0), ("cy", 0.0), ("radius", 0.3)]
                .map(|(k, v)| (k.to_string(), v))
                .into()
        })
    );
    // Replaying it gives the same shape, to the last bit.
    let model = idrag_shape::families::builtin("circle").unwrap();
    let field = ProceduralField::new(model, vec![0.3, 0.0, 0.0]);
    let replay = idrag_drag::solve(&field, &spec, idrag_drag::SolveOptions::default()).unwrap();
    assert_eq!(replay.theta, theta);

    // Undo, redo, reset.
    let u = post_on(&st, &id, "undo", None).await.json();
    assert_eq!(u["theta"], json!([0.3, 0.0, 0.0]));
    assert!(u["edit"].is_null());
    let nothing = post_on(&st, &id, "undo", None).await;
    assert_eq!(nothing.status, StatusCode::CONFLICT);
    assert!(nothing.error().contains("nothing to undo"));
    let r = post_on(&st, &id, "redo", None).await.json();
    assert_eq!(r["theta"], s["theta"]);
    let z = post_on(&st, &id, "reset", None).await.json();
    assert_eq!(z["theta"], json!([0.3, 0.0, 0.0]));
    assert_eq!(z["can_redo"], true);
    // A 2D model has no OBJ.
    let obj = get_on(&st, &id, "export/shape.obj").await;
    assert_eq!(obj.status, StatusCode::UNPROCESSABLE_ENTITY);
}

#[tokio::test]
async fn the_baseline_of_an_edit_is_computed_on_request() {
    let st = studio("circle", &[("radius", 0.3)]);
    let id = session(&st).await;
    let none = post_on(&st, &id, "baseline", None).await;
    assert_eq!(none.status, StatusCode::CONFLICT);
    let r = post_on(&st, &id, "edit", Some(&drag([0.0, 0.3], [0.0, 0.36], 300))).await;
    assert_eq!(r.status, StatusCode::ACCEPTED);
    wait(&st, &id).await;
    let v = get_on(&st, &id, "view?variant=baseline").await;
    assert_eq!(v.status, StatusCode::CONFLICT, "not computed yet");
    let b = post_on(&st, &id, "baseline", None).await;
    assert_eq!(b.status, StatusCode::ACCEPTED);
    assert_eq!(wait(&st, &id).await["state"], "done");
    let s = get(&st, &format!("/api/sessions/{id}")).await.json();
    let base = &s["edit"]["baseline"];
    assert_eq!(base["baseline"], true);
    // Baseline and ours are different solves of the same drag from the same start.
    assert_eq!(base["theta0"], s["edit"]["report"]["theta0"]);
    assert_ne!(base["theta"], s["edit"]["report"]["theta"]);
    assert_eq!(
        s["theta"], s["edit"]["report"]["theta"],
        "the shape is still ours"
    );
}

#[tokio::test]
async fn a_long_edit_shows_progress_refuses_a_second_and_can_be_cancelled() {
    let st = studio("circle", &[("radius", 0.3)]);
    let id = session(&st).await;
    let r = post_on(
        &st,
        &id,
        "edit",
        Some(&drag([0.3, 0.0], [0.42, 0.0], crate::MAX_ITERATIONS)),
    )
    .await;
    assert_eq!(r.status, StatusCode::ACCEPTED);
    let mut seen = 0;
    for _ in 0..400 {
        let j = get_on(&st, &id, "job").await.json();
        seen = j["iteration"].as_u64().unwrap();
        if seen > 0 {
            assert_eq!(j["total"], crate::MAX_ITERATIONS);
            assert!(j["energy"].as_f64().is_some());
            break;
        }
        tokio::time::sleep(std::time::Duration::from_millis(5)).await;
    }
    assert!(seen > 0, "no progress reported");
    let second = post_on(&st, &id, "edit", Some(&drag([0.3, 0.0], [0.4, 0.0], 10))).await;
    assert_eq!(second.status, StatusCode::CONFLICT);
    assert!(second.error().contains("running"));
    let undo = post_on(&st, &id, "undo", None).await;
    assert_eq!(undo.status, StatusCode::CONFLICT);
    // Another session is not blocked.
    let other = session(&st).await;
    let o = get(&st, &format!("/api/sessions/{other}")).await;
    assert_eq!(o.status, StatusCode::OK);
    let c = delete_on(&st, &id, "job").await;
    assert_eq!(c.status, StatusCode::OK);
    let j = wait(&st, &id).await;
    assert_eq!(j["state"], "cancelled");
    assert!(j["iteration"].as_u64().unwrap() < crate::MAX_ITERATIONS as u64);
    let s = get(&st, &format!("/api/sessions/{id}")).await.json();
    assert_eq!(s["length"], 0, "a cancelled edit is not applied");
    assert_eq!(s["theta"], json!([0.3, 0.0, 0.0]));
}

#[tokio::test]
async fn malformed_requests_get_a_4xx_with_a_message() {
    let st = studio("circle", &[("radius", 0.3)]);
    let id = session(&st).await;
    let edit = format!("/api/sessions/{id}/edit");
    let cases: Vec<(&str, String, &str)> = vec![
        ("not JSON", "{".into(), "request body"),
        ("unknown field", r#"{"spec": {"constraints": []}, "oops": 1}"#.into(), "oops"),
        ("no constraints", r#"{"spec": {"constraints": []}}"#.into(), "1..=64"),
        (
            "3 coordinates on a 2D model",
            r#"{"spec": {"constraints": [{"kind": "pin", "point": [0.3, 0, 0]}]}}"#.into(),
            "constraints[0]",
        ),
        (
            "a point off the surface",
            r#"{"spec": {"constraints": [{"kind": "drag", "source": [0, 0], "target": [0.1, 0]}]}}"#
                .into(),
            "constraints[0]",
        ),
        (
            "too many iterations",
            drag([0.3, 0.0], [0.4, 0.0], crate::MAX_ITERATIONS + 1),
            "at most",
        ),
        (
            "start given",
            r#"{"spec": {"constraints": [{"kind": "pin", "point": [0.3, 0]}], "start": {"params": {}}}}"#
                .into(),
            "start",
        ),
        (
            "an unknown parameter frozen",
            r#"{"spec": {"constraints": [{"kind": "pin", "point": [0.3, 0]}], "freeze": ["nope"]}}"#
                .into(),
            "nope",
        ),
    ];
    for (what, body, says) in cases {
        let r = post(&st, &edit, Some(&body)).await;
        assert!(r.status.is_client_error(), "{what}: {}", r.status);
        assert!(r.error().contains(says), "{what}: `{}`", r.error());
    }
    let pick = format!("/api/sessions/{id}/pick");
    for (body, says) in [
        (r#"{"point": [0.3]}"#, "two finite numbers"),
        (r#"{"pixel": [1, 2]}"#, "needs `point`"),
        (r#"{"point": [0.3, 0], "radius": -1}"#, "radius"),
    ] {
        let r = post(&st, &pick, Some(body)).await;
        assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{body}");
        assert!(r.error().contains(says), "{body}: {}", r.error());
    }
    for q in ["size=0", "size=abc", "variant=sideways", "distance=0.1"] {
        let r = get(&st, &format!("/api/sessions/{id}/view?{q}")).await;
        assert!(r.status.is_client_error(), "{q}: {}", r.status);
        assert!(!r.error().is_empty(), "{q}");
    }
    let gone = get(&st, "/api/sessions/0123/view").await;
    assert_eq!(gone.status, StatusCode::NOT_FOUND);
    assert!(gone.error().contains("no session `0123`"));
    let no_job = get_on(&st, &id, "job").await;
    assert_eq!(no_job.status, StatusCode::NOT_FOUND);
    let no_edit = get_on(&st, &id, "export/edit.json").await;
    assert_eq!(no_edit.status, StatusCode::CONFLICT);
}

#[tokio::test]
async fn a_3d_click_through_the_camera_picks_the_sphere_and_a_drag_grows_it() {
    let st = studio("sphere", &[("radius", 0.4)]);
    let id = session(&st).await;
    let m = get(&st, "/api/model").await.json();
    let cam = m["camera"].clone();
    let p = post_on(
        &st,
        &id,
        "pick",
        Some(&json!({"pixel": [64, 64], "size": 128, "camera": cam}).to_string()),
    )
    .await;
    assert_eq!(p.status, StatusCode::OK, "{}", p.error());
    let p = p.json();
    let point: Vec<f64> = serde_json::from_value(p["point"].clone()).unwrap();
    let r = point.iter().map(|v| v * v).sum::<f64>().sqrt();
    assert!((r - 0.4).abs() < 1e-4, "{point:?}");
    let miss = post_on(
        &st,
        &id,
        "pick",
        Some(&json!({"pixel": [1, 1], "size": 128, "camera": cam}).to_string()),
    )
    .await;
    assert_eq!(miss.status, StatusCode::UNPROCESSABLE_ENTITY);
    let target: Vec<f64> = point.iter().map(|v| v * 1.2).collect();
    let body = json!({"spec": {
        "constraints": [{"kind": "drag", "source": point, "target": target}],
        "solver": {"iterations": 300},
        "freeze": ["cx", "cy", "cz"]
    }});
    let e = post_on(&st, &id, "edit", Some(&body.to_string())).await;
    assert_eq!(e.status, StatusCode::ACCEPTED, "{}", e.error());
    assert_eq!(wait(&st, &id).await["state"], "done");
    let s = get(&st, &format!("/api/sessions/{id}")).await.json();
    let radius = s["parameters"][0]["value"].as_f64().unwrap();
    assert!((radius - 0.48).abs() < 2e-3, "radius {radius}");
    let v = get_on(&st, &id, "view?size=48&orbit=80&elevation=-30&distance=4").await;
    assert_eq!(v.status, StatusCode::OK);
    let obj = get_on(&st, &id, "export/shape.obj?resolution=16").await;
    assert_eq!(obj.status, StatusCode::OK);
    // The real export: a sphere of the edited radius about the (frozen) centre.
    let text = String::from_utf8_lossy(&obj.body).to_string();
    let centre: Vec<f64> = (1..4)
        .map(|k| s["parameters"][k]["value"].as_f64().unwrap())
        .collect();
    let vertices: Vec<Vec<f64>> = text
        .lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| l.split_whitespace().map(|x| x.parse().unwrap()).collect())
        .collect();
    assert!(vertices.len() > 100 && text.lines().any(|l| l.starts_with("f ")));
    for v in &vertices {
        let r = (0..3)
            .map(|k| (v[k] - centre[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!((r - radius).abs() < 0.01, "vertex at radius {r}");
    }
    // The WebGL view's mesh: the same surface, with the field's unit normals.
    let m = get_on(&st, &id, "mesh?resolution=32").await;
    assert_eq!(m.status, StatusCode::OK, "{}", m.error());
    let (base, faces) = crate::surface::decode_mesh(&m.body).unwrap();
    assert!(!faces.is_empty());
    for (v, nrm) in base.vertices.iter().zip(&base.normals) {
        let p: Vec<f64> = (0..3).map(|k| v[k] as f64 - centre[k]).collect();
        let r = p.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((r - radius).abs() < 0.01, "vertex at radius {r}");
        let along: f64 = (0..3).map(|k| nrm[k] as f64 * p[k] / r).sum();
        assert!(along > 0.999, "normal · radial direction {along}");
    }
    let n = base.vertices.len() as u32;
    assert!(faces.iter().flatten().all(|&i| i < n));
}

/// `GET live/stream` of session `id`: an event stream.
async fn live_stream(st: &Studio, id: &str) -> axum::body::BodyDataStream {
    let req = Request::builder()
        .uri(format!("/api/sessions/{id}/live/stream"))
        .body(Body::empty())
        .unwrap();
    let resp = st.router().oneshot(req).await.unwrap();
    assert_eq!(resp.status(), StatusCode::OK);
    assert!(
        resp.headers()["content-type"]
            .to_str()
            .unwrap()
            .starts_with("text/event-stream")
    );
    resp.into_body().into_data_stream()
}

/// `GET live/frames` of session `id`: the binary stream.
async fn live_frames(st: &Studio, id: &str) -> axum::body::BodyDataStream {
    live_frames_naming(st, id, "").await
}

/// `GET live/frames{query}` of session `id` (`?mesh=` the page's mesh).
async fn live_frames_naming(st: &Studio, id: &str, query: &str) -> axum::body::BodyDataStream {
    let req = Request::builder()
        .uri(format!("/api/sessions/{id}/live/frames{query}"))
        .body(Body::empty())
        .unwrap();
    let resp = st.router().oneshot(req).await.unwrap();
    assert_eq!(resp.status(), StatusCode::OK);
    assert_eq!(resp.headers()["content-type"], "application/octet-stream");
    resp.into_body().into_data_stream()
}

/// The next message of the binary stream: its JSON header and its payload.
async fn next_message(
    stream: &mut (impl futures_util::Stream<Item = Result<axum::body::Bytes, axum::Error>> + Unpin),
    buffer: &mut Vec<u8>,
) -> (Value, Vec<u8>) {
    use futures_util::StreamExt;
    loop {
        if let Some(message) = crate::take_message(buffer) {
            return message;
        }
        let chunk = tokio::time::timeout(std::time::Duration::from_secs(20), stream.next())
            .await
            .expect("a message within 20 s")
            .expect("the stream goes on")
            .unwrap();
        buffer.extend_from_slice(&chunk);
    }
}

/// A mesh frame's vertices and normals as the page decodes them ([`crate::surface`]).
fn mesh_base(bytes: &[u8]) -> FrameBase {
    crate::surface::decode_mesh(bytes).unwrap().0
}

/// The next server-sent event of a stream: `(name, data)`.
async fn next_event(
    stream: &mut (impl futures_util::Stream<Item = Result<axum::body::Bytes, axum::Error>> + Unpin),
    buffer: &mut String,
) -> (String, Value) {
    use futures_util::StreamExt;
    loop {
        if let Some(end) = buffer.find("\n\n") {
            let block: String = buffer.drain(..end + 2).collect();
            let mut name = String::new();
            let mut data = String::new();
            for line in block.lines() {
                if let Some(v) = line.strip_prefix("event: ") {
                    name = v.to_string();
                } else if let Some(v) = line.strip_prefix("data: ") {
                    data += v;
                }
            }
            if !name.is_empty() {
                return (name, serde_json::from_str(&data).unwrap());
            }
            continue;
        }
        let chunk = tokio::time::timeout(std::time::Duration::from_secs(20), stream.next())
            .await
            .expect("an event within 20 s")
            .expect("the stream goes on")
            .unwrap();
        buffer.push_str(&String::from_utf8_lossy(&chunk));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_live_drag_streams_surfaces_while_moving_and_one_edit_on_release() {
    let st = studio("circle", &[("radius", 0.3)]);
    let id = session(&st).await;
    let url = |p: &str| format!("/api/sessions/{id}/{p}");
    let start = json!({"spec": {
        "constraints": [{"kind": "drag", "source": [0.3, 0.0], "target": [0.3, 0.0],
                         "terms": {"curvature": 0.01}}]
    }});
    // The constraint the mouse moves must be a drag.
    let mut pin = start.clone();
    pin["drag"] = json!(1);
    let r = post(&st, &url("live"), Some(&pin.to_string())).await;
    assert_eq!(r.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", r.error());
    let r = post(&st, &url("live/target"), Some(r#"{"target": [0.3, 0.0]}"#)).await;
    assert_eq!(
        r.status,
        StatusCode::CONFLICT,
        "no live drag yet: {}",
        r.error()
    );
    let r = post(&st, &url("live"), Some(&start.to_string())).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.error());
    // A second drag in the same session waits for the first.
    let again = post(&st, &url("edit"), Some(&drag([0.3, 0.0], [0.4, 0.0], 10))).await;
    assert_eq!(again.status, StatusCode::CONFLICT);
    let mut stream = live_stream(&st, &id).await;
    let mut buffer = String::new();
    // Move the mouse: a surface comes back whose θ has followed the target.
    let bad = post(&st, &url("live/target"), Some(r#"{"target": [0.35]}"#)).await;
    assert_eq!(bad.status, StatusCode::UNPROCESSABLE_ENTITY);
    let r = post(&st, &url("live/target"), Some(r#"{"target": [0.35, 0.0]}"#)).await;
    assert_eq!(r.status, StatusCode::NO_CONTENT, "{}", r.error());
    let on_circle = |theta: &Value, p: [f64; 2]| {
        let t: Vec<f64> = theta
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        ((p[0] - t[1]).hypot(p[1] - t[2]) - t[0]).abs()
    };
    let moved = loop {
        let (name, e) = next_event(&mut stream, &mut buffer).await;
        assert_eq!(name, "surface", "{e}");
        assert_eq!(e["final"], false);
        assert_eq!(e["format"], "png");
        if on_circle(&e["theta"], [0.35, 0.0]) < 1e-4 {
            break e;
        }
    };
    let png = base64::Engine::decode(
        &base64::engine::general_purpose::STANDARD,
        moved["data"].as_str().unwrap(),
    )
    .unwrap();
    assert_eq!(&png[1..4], b"PNG");
    // Release further out: the final surface is the drag solved as one edit.
    let r = post(&st, &url("live/release"), Some(r#"{"target": [0.4, 0.0]}"#)).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.error());
    let last = loop {
        let (name, e) = next_event(&mut stream, &mut buffer).await;
        assert_eq!(name, "surface", "{e}");
        if e["final"] == true {
            break e;
        }
    };
    assert!(
        on_circle(&last["theta"], [0.4, 0.0]) < 1e-5,
        "{}",
        last["theta"]
    );
    // The stream ends with the job (it stayed open with keep-alives before).
    let closed = tokio::time::timeout(
        std::time::Duration::from_secs(5),
        futures_util::StreamExt::next(&mut stream),
    )
    .await
    .expect("the stream closes after the final surface");
    assert!(closed.is_none(), "{closed:?}");
    assert_eq!(wait(&st, &id).await["state"], "done");
    let s = get(&st, &format!("/api/sessions/{id}")).await.json();
    assert_eq!(s["length"], 1, "one history entry per drag");
    // A late listener gets the final surface once, and the stream closes.
    let mut late = live_stream(&st, &id).await;
    let mut late_buffer = String::new();
    let (name, e) = next_event(&mut late, &mut late_buffer).await;
    assert_eq!(
        (name.as_str(), e["final"].as_bool()),
        ("surface", Some(true))
    );
    let closed = tokio::time::timeout(
        std::time::Duration::from_secs(5),
        futures_util::StreamExt::next(&mut late),
    )
    .await
    .expect("a late stream closes too");
    assert!(closed.is_none());
    assert_eq!(s["theta"], last["theta"]);
    assert_eq!(
        s["edit"]["spec"]["constraints"][0]["target"],
        json!([0.4, 0.0])
    );
    assert_eq!(s["edit"]["report"]["method"], "lm");
    // The exported edit replays to the same θ (a plain solve from the drag's start).
    let spec: EditSpec = serde_json::from_value(s["edit"]["spec"].clone()).unwrap();
    let model = idrag_shape::families::builtin("circle").unwrap();
    let theta0 = model.with_overrides(&[("radius".into(), 0.3)]).unwrap();
    let replay = idrag_drag::solve(
        &ProceduralField::new(model, theta0),
        &spec,
        idrag_drag::SolveOptions::default(),
    )
    .unwrap();
    assert_eq!(json!(replay.theta), s["theta"]);
    // The drag is over.
    let r = post(&st, &url("live/target"), Some(r#"{"target": [0.3, 0.0]}"#)).await;
    assert_eq!(r.status, StatusCode::CONFLICT);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cancelled_live_drag_leaves_the_shape_and_frees_the_session() {
    let st = studio("circle", &[("radius", 0.3)]);
    let id = session(&st).await;
    let url = |p: &str| format!("/api/sessions/{id}/{p}");
    let start = json!({"spec": {
        "constraints": [{"kind": "drag", "source": [0.3, 0.0], "target": [0.3, 0.0]}]
    }});
    let r = post(&st, &url("live"), Some(&start.to_string())).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.error());
    post(&st, &url("live/target"), Some(r#"{"target": [0.33, 0.0]}"#)).await;
    let r = call(&st, Method::DELETE, &url("job"), None).await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(wait(&st, &id).await["state"], "cancelled");
    let s = get(&st, &format!("/api/sessions/{id}")).await.json();
    assert_eq!(s["length"], 0);
    assert_eq!(s["theta"], json!([0.3, 0.0, 0.0]));
    // The session takes a new drag.
    let r = post(&st, &url("live"), Some(&start.to_string())).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.error());
}

/// A θ with no surface inside the domain: the exact frame is empty and says so.
#[test]
fn an_exact_frame_without_a_surface_is_empty_and_says_so() {
    let doc = ModelDocument::open(&ModelSource {
        model: "sphere".into(),
        ..Default::default()
    })
    .unwrap();
    // The sphere moved out of the domain far enough that no lattice point is inside.
    let gone =
        crate::live::exact_frame(&doc.model, &[0.05, 5.0, 5.0, 5.0], 108, None, None).unwrap();
    assert_eq!((gone.vertices, gone.faces), (0, 0));
    assert_eq!(gone.kind, crate::live::FrameKind::Exact);
    assert!(
        gone.note.as_deref().unwrap().contains("no surface"),
        "{:?}",
        gone.note
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_3d_live_drag_streams_a_mesh_then_positions_and_delete_stops_the_release_solve() {
    let st = studio("sphere", &[("radius", 0.4)]);
    let id = session(&st).await;
    let url = |p: &str| format!("/api/sessions/{id}/{p}");
    // The page's mesh first: the drag starts from it.
    let r = get(&st, &url("mesh")).await;
    assert_eq!(r.status, StatusCode::OK);
    let live = |iterations: usize| {
        json!({"spec": {
            "constraints": [{"kind": "drag", "source": [0.0, 0.4, 0.0], "target": [0.0, 0.4, 0.0]}],
            "solver": {"method": "adam", "iterations": iterations, "steps": 1, "learning_rate": 1e-7}
        }})
        .to_string()
    };
    let r = post(&st, &url("live"), Some(&live(200))).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.error());
    let mut stream = live_stream(&st, &id).await;
    let mut buffer = String::new();
    // A target outside the domain is refused, naming the domain.
    let out = post(
        &st,
        &url("live/target"),
        Some(r#"{"target": [0.0, 1.5, 0.0]}"#),
    )
    .await;
    assert_eq!(out.status, StatusCode::UNPROCESSABLE_ENTITY);
    assert!(out.error().contains("[-1, 1]"), "{}", out.error());
    let mut formats = Vec::new();
    let mut shown = None;
    for k in 1..=40 {
        let t = format!(r#"{{"target": [0.0, {}, 0.0]}}"#, 0.4 + 0.002 * k as f64);
        post(&st, &url("live/target"), Some(&t)).await;
        tokio::time::sleep(std::time::Duration::from_millis(10)).await;
        if k % 10 == 0 {
            let (name, e) = next_event(&mut stream, &mut buffer).await;
            assert_eq!(name, "surface", "{e}");
            let bytes = base64::Engine::decode(
                &base64::engine::general_purpose::STANDARD,
                e["data"].as_str().unwrap(),
            )
            .unwrap();
            match e["format"].as_str().unwrap() {
                "mesh" => shown = Some(mesh_base(&bytes)),
                "offsets" => {
                    // Of the mesh this stream sent last (a stream that named no
                    // mesh gets the page's first).
                    let base = shown.as_ref().expect("a mesh before offsets");
                    let drawn = crate::surface::decode_offsets(base, &bytes).unwrap();
                    assert_eq!(drawn.len() as u64, e["vertices"].as_u64().unwrap());
                }
                f => panic!("format {f}"),
            }
            assert!(
                ["advected", "exact"].contains(&e["kind"].as_str().unwrap()),
                "{e}"
            );
            assert!(e["faces"].as_u64().unwrap() > 1000);
            // (Version 0 is the page's own mesh, exact, sent to a stream that did
            // not name it; the drag's frames measure their error.)
            if e["version"] != 0 {
                assert!(e["error"].as_f64().unwrap() < 0.01, "{}", e["error"]);
            }
            formats.push(e["format"].as_str().unwrap().to_string());
        }
    }
    assert!(shown.is_some(), "{formats:?}");
    let r = post(
        &st,
        &url("live/release"),
        Some(r#"{"target": [0.0, 0.5, 0.0]}"#),
    )
    .await;
    assert_eq!(r.status, StatusCode::ACCEPTED);
    assert_eq!(wait(&st, &id).await["state"], "done");
    // The release's exact mesh is the one the next drag starts from.
    let session = st.session(&id).unwrap();
    let theta = crate::error::lock(&session).theta().to_vec();
    let shown = crate::error::lock(&session).shown_mesh(&theta);
    assert!(shown.is_some_and(|s| !s.shown.mesh.faces.is_empty()));
    // A release solve that runs long is stopped by DELETE job.
    let r = post(&st, &url("live"), Some(&live(190_000))).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.error());
    post(
        &st,
        &url("live/release"),
        Some(r#"{"target": [0.0, 0.55, 0.0]}"#),
    )
    .await;
    // Cancel once the solve after release runs.
    let job = loop {
        let job = get(&st, &url("job")).await.json();
        if job["phase"] != "live" || job["state"] != "running" {
            break job;
        }
        tokio::time::sleep(std::time::Duration::from_millis(1)).await;
    };
    assert_eq!(
        (job["state"].as_str(), job["phase"].as_str()),
        (Some("running"), Some("ours")),
        "{job}"
    );
    let r = call(&st, Method::DELETE, &url("job"), None).await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(wait(&st, &id).await["state"], "cancelled");
    let s = get(&st, &format!("/api/sessions/{id}")).await.json();
    assert_eq!(s["length"], 1, "the cancelled drag left the history alone");
}

/// A client that reads the binary stream (`live/frames`) slowly still gets only
/// frames it can draw: each offsets frame names the mesh frame it moves, that is
/// the last mesh frame this client received (the stream sends it first when the
/// newest event is offsets for a mesh the client missed), and it decodes onto that
/// mesh (2 bytes a vertex); the release's final surface arrives.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_slow_reader_gets_every_positions_frame_after_its_mesh() {
    // The table: meshing it takes long enough that most frames carry the last mesh.
    let st = studio("table", &[]);
    let id = session(&st).await;
    let url = |p: &str| format!("/api/sessions/{id}/{p}");
    let body = json!({"spec": {
        "constraints": [{"kind": "drag", "source": [0.0, 0.375, 0.0], "target": [0.0, 0.375, 0.0]}]
    }})
    .to_string();
    let r = post(&st, &url("live"), Some(&body)).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.error());
    let mut stream = live_frames(&st, &id).await;
    let mut mover = {
        let (st, url) = (st.clone(), url("live/target"));
        tokio::spawn(async move {
            for k in 1..=120 {
                let t = format!(r#"{{"target": [0.0, {}, 0.0]}}"#, 0.375 + 0.001 * k as f64);
                post(&st, &url, Some(&t)).await;
                tokio::time::sleep(std::time::Duration::from_millis(8)).await;
            }
        })
    };
    let mut buffer = Vec::new();
    let (mut mesh, mut versions, mut positions) = (None::<(u64, FrameBase)>, Vec::new(), 0);
    let mut check = |e: &Value, payload: &[u8]| {
        let version = e["version"].as_u64().unwrap();
        versions.push(version);
        match e["format"].as_str().unwrap() {
            "mesh" => mesh = Some((version, mesh_base(payload))),
            "offsets" => {
                positions += 1;
                let (m, base) = mesh
                    .as_ref()
                    .expect("a mesh frame before any offsets frame");
                assert_eq!(
                    e["mesh"].as_u64(),
                    Some(*m),
                    "offsets for mesh {} after mesh {m}",
                    e["mesh"]
                );
                let drawn = crate::surface::decode_offsets(base, payload).unwrap();
                assert!(drawn.iter().flatten().all(|c| c.is_finite()));
                assert!(payload.len() as f64 <= 2.5 * drawn.len() as f64);
            }
            f => panic!("format {f}"),
        }
    };
    // Read while the mouse moves. A stream sends nothing once the drag rests and its
    // newest surface was read, so the mover's end (not a frame) ends this loop;
    // `next_message` keeps what it read so far in `buffer`.
    loop {
        let (e, payload) = tokio::select! {
            message = next_message(&mut stream, &mut buffer) => message,
            _ = &mut mover => break,
        };
        assert_eq!(e["event"], "surface", "{e}");
        check(&e, &payload);
        // A slow reader: the stream keeps only the newest event meanwhile.
        tokio::time::sleep(std::time::Duration::from_millis(60)).await;
    }
    let r = post(
        &st,
        &url("live/release"),
        Some(r#"{"target": [0.0, 0.5, 0.0]}"#),
    )
    .await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.error());
    loop {
        let (e, payload) = next_message(&mut stream, &mut buffer).await;
        assert_eq!(e["event"], "surface", "{e}");
        check(&e, &payload);
        if e["final"] == true {
            break;
        }
    }
    assert_eq!(wait(&st, &id).await["state"], "done");
    let skipped = versions.windows(2).filter(|w| w[1] > w[0] + 1).count();
    assert!(
        skipped > 0 && positions > 0,
        "the reader was slow enough to miss frames: {versions:?}"
    );
}

/// A page that names the mesh it fetched (`GET mesh`'s token) never gets that mesh
/// from the live stream: offsets of it (version 0) along the normals it has, or of
/// a remesh the stream sent (the first refresh replaces a page mesh finer than a
/// live drag needs), and they decode onto the sphere at each frame's θ; a stream that does not
/// name it (or names another) gets that mesh first, the very bytes `GET mesh` sent.
/// The final surface names the token the next drag's stream can give.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stream_that_names_the_pages_mesh_sends_only_offsets_of_it() {
    let st = studio("sphere", &[("radius", 0.4)]);
    let id = session(&st).await;
    let url = |p: &str| format!("/api/sessions/{id}/{p}");
    let page = get(&st, &url("mesh")).await;
    let token = page.mesh_token.clone().expect("GET mesh names its mesh");
    // The mesh each offsets frame may name: the page's (0), then any the stream sent.
    let mut bases = std::collections::HashMap::from([(0u64, mesh_base(&page.body))]);
    let body = json!({"spec": {
        "constraints": [{"kind": "drag", "source": [0.0, 0.4, 0.0], "target": [0.0, 0.4, 0.0]}]
    }})
    .to_string();
    let r = post(&st, &url("live"), Some(&body)).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.error());
    let mut named = live_frames_naming(&st, &id, &format!("?mesh={token}")).await;
    let mut unnamed = live_frames(&st, &id).await;
    let mut other = live_frames_naming(&st, &id, "?mesh=999999999").await;
    let (mut b1, mut b2, mut b3) = (Vec::new(), Vec::new(), Vec::new());
    // Before the mouse moves (no refresh can have replaced the page's mesh yet) a
    // stream that does not name it gets it first.
    for (stream, buffer) in [(&mut unnamed, &mut b2), (&mut other, &mut b3)] {
        let (e, payload) = next_message(stream, buffer).await;
        assert_eq!(
            (e["format"].as_str(), e["version"].as_u64()),
            (Some("mesh"), Some(0)),
            "{e}"
        );
        assert!(payload == page.body, "the page's mesh as GET mesh sent it");
    }
    let doc = st.doc().clone();
    let mut offsets = 0;
    for k in 1..=30 {
        let t = format!(r#"{{"target": [0.0, {}, 0.0]}}"#, 0.4 + 0.002 * k as f64);
        post(&st, &url("live/target"), Some(&t)).await;
        let (e, payload) = next_message(&mut named, &mut b1).await;
        if e["format"] == "offsets" {
            offsets += 1;
            let base = &bases[&e["mesh"].as_u64().unwrap()];
            let drawn = crate::surface::decode_offsets(base, &payload).unwrap();
            let theta: Vec<f64> = serde_json::from_value(e["theta"].clone()).unwrap();
            let mut f = vec![0.0; drawn.len()];
            doc.sdf_at(&theta).eval_batch(&drawn, &mut f);
            let worst = f.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            assert!(
                worst < 3e-3,
                "frame {} is {worst} off the sphere",
                e["version"]
            );
        } else {
            assert_ne!(e["version"], 0, "the page's own mesh came back: {e}");
            bases.insert(e["version"].as_u64().unwrap(), mesh_base(&payload));
        }
        tokio::time::sleep(std::time::Duration::from_millis(16)).await;
    }
    assert!(offsets > 5, "{offsets} offsets frames");
    post(
        &st,
        &url("live/release"),
        Some(r#"{"target": [0.0, 0.46, 0.0]}"#),
    )
    .await;
    let last = loop {
        let (e, _) = next_message(&mut named, &mut b1).await;
        if e["final"] == true {
            break e;
        }
    };
    assert_eq!(wait(&st, &id).await["state"], "done");
    let session = st.session(&id).unwrap();
    let kept = crate::error::lock(&session).shown.clone().unwrap();
    assert_eq!(last["page_mesh"].as_u64(), Some(kept.token), "{last}");
}

/// Open live streams are bounded per session and per studio, each with a 429 that
/// names the limit; a stream's slot comes back when its client leaves.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn open_live_streams_are_bounded_per_session_and_per_studio() {
    let st = studio("circle", &[("radius", 0.3)]);
    let start = json!({"spec": {
        "constraints": [{"kind": "drag", "source": [0.3, 0.0], "target": [0.3, 0.0]}]
    }})
    .to_string();
    let stream_status = |id: String| {
        let st = st.clone();
        async move {
            let req = Request::builder()
                .uri(format!("/api/sessions/{id}/live/stream"))
                .body(Body::empty())
                .unwrap();
            let resp = st.router().oneshot(req).await.unwrap();
            (resp.status(), resp)
        }
    };
    let per_session = idrag_limits::STUDIO_STREAMS_PER_SESSION.max as usize;
    let per_studio = idrag_limits::STUDIO_STREAMS.max as usize;
    let mut held = Vec::new();
    let mut ids = Vec::new();
    for _ in 0..per_studio.div_ceil(per_session) + 1 {
        let id = session(&st).await;
        let r = post_on(&st, &id, "live", Some(&start)).await;
        assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.error());
        ids.push(id);
    }
    for id in &ids[..per_studio / per_session] {
        for _ in 0..per_session {
            let (status, resp) = stream_status(id.clone()).await;
            assert_eq!(status, StatusCode::OK);
            held.push(resp);
        }
        let (status, resp) = stream_status(id.clone()).await;
        assert_eq!(status, StatusCode::TOO_MANY_REQUESTS);
        let body = to_bytes(resp.into_body(), 1 << 16).await.unwrap();
        let message = serde_json::from_slice::<Value>(&body).unwrap()["error"].to_string();
        let want = format!("this session has {per_session} live streams open");
        assert!(message.contains(&want), "{message}");
    }
    let last = ids.last().unwrap().clone();
    let (status, resp) = stream_status(last.clone()).await;
    assert_eq!(status, StatusCode::TOO_MANY_REQUESTS);
    let body = to_bytes(resp.into_body(), 1 << 16).await.unwrap();
    let want = format!("the studio has {per_studio} live streams open");
    assert!(String::from_utf8_lossy(&body).contains(&want));
    // The other calls are answered, and a stream whose client left frees its place.
    assert_eq!(get(&st, "/api/model").await.status, StatusCode::OK);
    drop(held.pop());
    assert_eq!(stream_status(last).await.0, StatusCode::OK);
    for id in &ids {
        delete_on(&st, id, "job").await;
    }
}

/// A decoder's release is checked for parts on a 128³ mesh of the whole domain
/// (most of the release's time), so the stream sends the solve's exact surface,
/// traced from the mesh shown, before it: an exact frame that is not the final
/// one, at the final θ (the check kept the solve), and the same surface as the
/// final's (the same marching cubes on the same lattice where the trace reached).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_decoders_release_streams_its_exact_surface_before_the_parts_check() {
    let source = ModelSource {
        model: "checkpoints/tables".into(),
        shape: Some(0),
        ..Default::default()
    };
    let st = Studio::new(Arc::new(ModelDocument::open(&source).unwrap()));
    let id = session(&st).await;
    let url = |p: &str| format!("/api/sessions/{id}/{p}");
    let page = get(&st, &url("mesh")).await;
    let token = page.mesh_token.clone().expect("GET mesh names its mesh");
    let top = [0.0, 0.360494, 0.0];
    let body = json!({"spec": {"constraints": [{"kind": "drag", "source": top, "target": top}]}});
    let r = post(&st, &url("live"), Some(&body.to_string())).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.error());
    let mut stream = live_frames_naming(&st, &id, &format!("?mesh={token}")).await;
    for k in 1..=10 {
        let t = json!({"target": [0.0, top[1] + 0.005 * k as f64, 0.0]});
        post(&st, &url("live/target"), Some(&t.to_string())).await;
        tokio::time::sleep(std::time::Duration::from_millis(16)).await;
    }
    let t = json!({"target": [0.0, top[1] + 0.05, 0.0]});
    let r = post(&st, &url("live/release"), Some(&t.to_string())).await;
    assert_eq!(r.status, StatusCode::ACCEPTED, "{}", r.error());
    // (The stream may still hold a frame of the drag, a remesh among them.)
    let mut buffer = Vec::new();
    let mut exact = None;
    let last = loop {
        let (e, payload) = next_message(&mut stream, &mut buffer).await;
        assert_eq!(e["event"], "surface", "{e}");
        if e["final"] == true {
            break (e, mesh_base(&payload));
        }
        if e["kind"] == "exact" && e["format"] == "mesh" {
            exact = Some((e, mesh_base(&payload)));
        }
    };
    let (e, early) = exact.expect("an exact surface before the final one");
    assert_eq!(
        e["theta"], last.0["theta"],
        "the check kept the solve's result"
    );
    let (a, b) = (&early.vertices, &last.1.vertices);
    assert_eq!(a.len(), b.len());
    // Every 97th vertex of the early surface, to its nearest in the final one.
    let far = a
        .iter()
        .step_by(97)
        .map(|p| {
            b.iter()
                .map(|q| (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f32>())
                .fold(f32::INFINITY, f32::min)
        })
        .fold(0.0f32, f32::max)
        .sqrt();
    assert!(
        far < 1e-4,
        "a vertex of the early surface {far} from the final one"
    );
    assert_eq!(wait(&st, &id).await["state"], "done");
}
