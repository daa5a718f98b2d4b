"""``torcreep explore``: a local web app to explore the model (the report's GUI, Figure 46).

Dash (Plotly) serves five pages: Track (Figures 47, 49, 50), Compare (51, 52),
Twin-disc (37, 41), Creep curves (33) and Measured data (the diagnosis). The
callbacks only call the library. Every plot exports as PNG (Plotly's camera
button) and CSV; a Track scenario saves and loads as the command line's TOML.
The server binds 127.0.0.1 only.
"""

from __future__ import annotations

import base64
import io
import socket
import tempfile
import threading
import warnings
from pathlib import Path

import numpy as np

from torcreep._validation import toml_module

tomllib = toml_module()

__all__ = ["create_app", "free_port", "serve", "track_figures"]

HOST = "127.0.0.1"


def free_port() -> int:
    """A free TCP port on the loopback interface."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


# --- pure figure builders (also used by bench/bench_explore.py) --------------------------

def _study(values: dict):
    from torcreep.studies.scenario import study_from_dict

    doc = {"product": {"name": values["product"]},
           "application": {"dose": values["dose"], "every": int(values["every"]),
                           "first_pass": int(values["first"]), "last_pass": int(values["last"]),
                           "pickup_efficiency": float(values["pickup"])},
           "traffic": {"passes": int(values["passes"]), "load": float(values["load"]),
                       "speed": float(values["speed"]), "creepage": float(values["creepage"])},
           "track": {"length": float(values["length"])}}
    return study_from_dict(doc, where="track page")


def track_figures(values: dict, show_pass: int, keep_text: str):
    """Figure 47 (masses and friction for one pass) and Figures 49/50 (friction, several passes)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    from torcreep.sim.field import simulate_field

    study = _study(values)
    P = study.scenario.traffic.n_passes
    keep = sorted({int(k) for k in str(keep_text).replace(" ", "").split(",") if k} | {P})
    keep = [k for k in keep if 1 <= k <= P]
    show = min(max(int(show_pass or P), 1), P)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = simulate_field(study.scenario, keep=sorted(set(keep) | {show}), summaries=False)
    row = r.kept_passes.index(show)
    f1 = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.1,
                       subplot_titles=(f"a) product on wheel and rail after pass {show}",
                                       f"b) friction, pass {show}"))
    x = r.x.tolist()
    f1.add_trace(go.Scatter(x=x, y=(r.m_wheel[row] * 1e3).tolist(), name="wheel [g]"), 1, 1)
    f1.add_trace(go.Scatter(x=x, y=(r.m_rail[row] * 1e3).tolist(), name="rail [g]"), 1, 1)
    f1.add_trace(go.Scatter(x=x, y=r.mu[row].tolist(), name="mu"), 2, 1)
    f1.update_yaxes(title_text="TOR product mass [g]", row=1, col=1)
    f1.update_yaxes(title_text="coefficient of friction [-]", row=2, col=1)
    f1.update_xaxes(title_text="distance from applicator [m]", row=2, col=1)
    f1.update_layout(height=520, margin=dict(t=40, b=40))
    f2 = go.Figure()
    for k in keep:
        f2.add_trace(go.Scatter(x=x, y=r.mu[r.kept_passes.index(k)].tolist(), name=f"pass {k}"))
    f2.update_layout(height=360, xaxis_title="distance from applicator [m]",
                     yaxis_title="coefficient of friction [-]",
                     title="friction along the track for selected passes", margin=dict(t=40))
    return f1, f2, study


def compare_figure(values: dict, products, patterns_text: str, show_pass: int):
    """Figures 51 and 52: products and application patterns, friction along the track."""
    import dataclasses

    import plotly.graph_objects as go

    from torcreep.products.catalogue import get_product
    from torcreep.sim.field import Applicator, simulate_field
    from torcreep.studies.scenario import parse_mass

    study = _study(values)
    sc = study.scenario
    P = sc.traffic.n_passes
    show = min(max(int(show_pass or P), 1), P)
    fig = go.Figure()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for name in products or []:
            r = simulate_field(dataclasses.replace(sc, product=get_product(name)), keep=[show],
                               summaries=False)
            fig.add_trace(go.Scatter(x=r.x.tolist(), y=r.mu[0].tolist(), name=f"{name}, pass {show}"))
        for item in [t for t in (patterns_text or "").split(",") if t.strip()]:
            dose, _, every = item.strip().partition("/")
            app = Applicator(parse_mass(dose, "pattern dose"), int(every or 1))
            r = simulate_field(dataclasses.replace(sc, applicator=app), keep=[show], summaries=False)
            fig.add_trace(go.Scatter(x=r.x.tolist(), y=r.mu[0].tolist(),
                                     name=f"{app.dose * 1e3:g} g every {app.every}, pass {show}"))
    fig.update_layout(height=420, xaxis_title="distance from applicator [m]",
                      yaxis_title="coefficient of friction [-]", title="compared", margin=dict(t=40))
    return fig


def twin_disc_figure(product, dose_text, interval, apps, dry, p0_mpa, creepage, rig_factor):
    """Figures 37 and 41: friction and adhesion against load cycles for an application schedule."""
    import plotly.graph_objects as go

    from torcreep.products.catalogue import get_product
    from torcreep.sim.twindisc import TwinDiscRig, simulate_twin_disc
    from torcreep.studies.scenario import parse_mass

    dose = parse_mass(dose_text, "dose")
    if dose <= 0:
        raise ValueError(f"dose = {dose!r} is outside the accepted range > 0 kg")
    interval, apps, dry = int(interval), int(apps), int(dry)
    if interval < 1 or apps < 1 or dry < 0:
        raise ValueError("interval and applications must be >= 1, dry cycles >= 0")
    n = dry + interval * apps + 3 * interval
    applied = np.zeros(n)
    applied[dry + interval * np.arange(apps)] = dose
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = simulate_twin_disc(get_product(product), applied, float(creepage), float(p0_mpa) * 1e6,
                               rig=TwinDiscRig(rig_factor=float(rig_factor)))
    fig = go.Figure()
    cycles = np.arange(n).tolist()
    fig.add_trace(go.Scatter(x=cycles, y=r.mu.tolist(), name="coefficient of friction"))
    fig.add_trace(go.Scatter(x=cycles, y=r.adhesion.tolist(), name="adhesion T/N"))
    fig.update_layout(height=420, xaxis_title="load cycles", yaxis_title="[-]",
                      title=f"{product}: {dose * 1e3:g} g every {interval} cycles", margin=dict(t=40))
    return fig


def creep_figure(product, mass_g, load, speed, mu_clean, kA, kS, A, B):
    """Figure 33: clean and product creep curves (Eq. 2) at a product mass and load."""
    import plotly.graph_objects as go

    from torcreep.physics.creep import WheelRailGeometry, adhesion_coefficient, tor_creep_force_vec
    from torcreep.physics.polach import PolachParameters
    from torcreep.physics.tor import capped_mass, tor_friction_coefficient
    from torcreep.products.catalogue import get_product

    p = get_product(product)
    params = PolachParameters(float(mu_clean), float(kA), float(kS), float(A), float(B))
    a, b = WheelRailGeometry().semi_axes(float(load))
    s = np.linspace(0.0, 0.06, 121)
    mu = tor_friction_coefficient(capped_mass(float(mass_g) * 1e-3, p.kx), params.mu0, p.mu_TOR, p.km)
    fig = go.Figure()
    for label, m in (("clean", params.mu0), (f"{product} {float(mass_g):g} g (mu = {mu:.3f})", mu)):
        Fx, Fy = tor_creep_force_vec(float(load), float(speed), s, 0.0, 0.0, m, a, b, params=params)
        fig.add_trace(go.Scatter(x=(s * 100).tolist(),
                                 y=adhesion_coefficient(Fx, Fy, float(load)).tolist(), name=label))
    fig.update_layout(height=420, xaxis_title="creepage [%]", yaxis_title="adhesion T/N [-]",
                      title="creep curves (Polach, scaled by Eq. 2)", margin=dict(t=40))
    return fig


def figure_csv(figure: dict) -> str:
    """The traces of a figure as CSV: trace,x,y."""
    out = io.StringIO()
    out.write("trace,x,y\n")
    for tr in (figure or {}).get("data", []):
        name = str(tr.get("name", "")).replace(",", ";")
        for x, y in zip(tr.get("x", []), tr.get("y", [])):
            out.write(f"{name},{x},{y}\n")
    return out.getvalue()


# --- the app -----------------------------------------------------------------------------

TRACK_DEFAULTS = dict(product="FM-A", dose="0.2g", every=1, first=1, last=0, pickup=1.0,
                      passes=100, load=80000, speed=10, creepage=0.05, length=300)
_TRACK_FIELDS = list(TRACK_DEFAULTS)


def _num_input(id_, value, label, **kw):
    from dash import dcc, html

    return html.Label([label, dcc.Input(id=id_, value=value, debounce=True, **kw)],
                      style={"display": "inline-block", "margin": "4px 10px 4px 0"})


def _graph(id_):
    from dash import dcc, html

    return html.Div([dcc.Graph(id=id_, config={"displaylogo": False,
                                               "toImageButtonOptions": {"format": "png"}}),
                     html.Button("CSV", id=f"{id_}-csv"), dcc.Download(id=f"{id_}-dl")])


def create_app():
    """The Dash app (not started)."""
    from dash import Dash, Input, Output, State, dcc, html, no_update

    from torcreep.products.catalogue import load_catalogue

    products = list(load_catalogue())
    app = Dash(__name__, title="torcreep explorer")
    d = TRACK_DEFAULTS
    track = html.Div([
        html.Div([
            html.Label(["product ", dcc.Dropdown(products, d["product"], id="t-product",
                                                 clearable=False, style={"width": "180px"})],
                       style={"display": "inline-block", "margin-right": "10px"}),
            _num_input("t-dose", d["dose"], "dose ", type="text", size="8"),
            _num_input("t-every", d["every"], "every n-th axle ", type="number"),
            _num_input("t-first", d["first"], "first pass ", type="number"),
            _num_input("t-last", d["last"], "last pass (0: none) ", type="number"),
            _num_input("t-pickup", d["pickup"], "pick-up efficiency ", type="number", step=0.05),
            _num_input("t-passes", d["passes"], "passes ", type="number"),
            _num_input("t-load", d["load"], "load [N] ", type="number"),
            _num_input("t-speed", d["speed"], "speed [m/s] ", type="number"),
            _num_input("t-creepage", d["creepage"], "creepage ", type="number", step=0.005),
            _num_input("t-length", d["length"], "track [m] ", type="number"),
            _num_input("t-keep", "1,10,50,100", "passes shown ", type="text"),
        ]),
        html.Div(id="t-error", role="alert", style={"color": "#b00", "min-height": "1.4em"}),
        html.Label(["pass shown in a) and b): ", dcc.Slider(1, 100, 1, value=100, id="t-pass",
                                                            marks=None, tooltip={"always_visible": False})]),
        _graph("t-track-graph"), _graph("t-passes-graph"),
        html.Div([html.Button("Save scenario (TOML)", id="t-save"), dcc.Download(id="t-save-dl"),
                  dcc.Upload(html.Button("Load scenario (TOML)"), id="t-load-toml")]),
    ])
    compare = html.Div([
        dcc.Checklist(products, ["FM-A", "FM-B", "TOR-oil"], id="c-products", inline=True),
        _num_input("c-patterns", "0.05g/1, 0.2g/4", "patterns (dose/every) ", type="text", size="30"),
        _num_input("c-pass", 100, "pass ", type="number"),
        html.Div(id="c-error", role="alert", style={"color": "#b00"}),
        html.P("Uses the Track page's traffic and track."), _graph("c-graph")])
    twin = html.Div([
        html.Label(["product ", dcc.Dropdown(products, "FM-A", id="d-product", clearable=False,
                                             style={"width": "180px"})]),
        _num_input("d-dose", "0.05g", "dose ", type="text", size="8"),
        _num_input("d-interval", 3000, "every [cycles] ", type="number"),
        _num_input("d-apps", 5, "applications ", type="number"),
        _num_input("d-dry", 1000, "dry cycles first ", type="number"),
        _num_input("d-p0", 1500, "p0 [MPa] ", type="number"),
        _num_input("d-creepage", 0.01, "creepage ", type="number", step=0.005),
        _num_input("d-rig", 5, "rig factor on mass ", type="number"),
        html.Div(id="d-error", role="alert", style={"color": "#b00"}), _graph("d-graph")])
    creep = html.Div([
        html.Label(["product ", dcc.Dropdown(products, "FM-A", id="k-product", clearable=False,
                                             style={"width": "180px"})]),
        _num_input("k-mass", 0.1, "product mass [g] ", type="number", step=0.01),
        _num_input("k-load", 80000, "load [N] ", type="number"),
        _num_input("k-speed", 10, "speed [m/s] ", type="number"),
        _num_input("k-mu", 0.58, "mu_clean ", type="number", step=0.01),
        _num_input("k-kA", 0.85, "kA ", type="number", step=0.05),
        _num_input("k-kS", 0.85, "kS ", type="number", step=0.05),
        _num_input("k-A", 1.0, "A ", type="number", step=0.05),
        _num_input("k-B", 1.0, "B [s/m] ", type="number", step=0.1),
        html.Div(id="k-error", role="alert", style={"color": "#b00"}), _graph("k-graph")])
    measured = html.Div([
        html.P("Upload a measured CSV and its TOML (docs/measured.md), then run the diagnosis."),
        dcc.Upload(html.Button("Measurements (CSV)"), id="m-csv"), html.Span(id="m-csv-name"),
        dcc.Upload(html.Button("Meta (TOML)"), id="m-toml"), html.Span(id="m-toml-name"),
        html.Button("Run diagnosis", id="m-run"),
        dcc.Loading(html.Div([html.H3(id="m-cause"),
                              html.Div(id="m-error", role="alert", style={"color": "#b00"}),
                              dcc.Markdown(id="m-report"), html.Div(id="m-figures")]))])
    app.layout = html.Div([
        html.H2("torcreep explorer: top-of-rail products on the wheel-rail contact"),
        dcc.Tabs(id="tabs", value="track", children=[
            dcc.Tab(label="Track", value="track", children=track),
            dcc.Tab(label="Compare", value="compare", children=compare),
            dcc.Tab(label="Twin-disc", value="twindisc", children=twin),
            dcc.Tab(label="Creep curves", value="creep", children=creep),
            dcc.Tab(label="Measured data", value="measured", children=measured)])],
        style={"font-family": "sans-serif", "margin": "10px"})

    track_inputs = [Input(f"t-{k}", "value") for k in _TRACK_FIELDS]
    track_states = [State(f"t-{k}", "value") for k in _TRACK_FIELDS]

    @app.callback(Output("t-track-graph", "figure"), Output("t-passes-graph", "figure"),
                  Output("t-error", "children"), Output("t-pass", "max"),
                  *track_inputs, Input("t-pass", "value"), Input("t-keep", "value"))
    def _track(*args):
        values = dict(zip(_TRACK_FIELDS, args[:len(_TRACK_FIELDS)]))
        try:
            f1, f2, study = track_figures(values, args[-2], args[-1])
        except (ValueError, TypeError) as exc:
            return no_update, no_update, f"Cannot simulate: {exc}", no_update
        return f1, f2, "", study.scenario.traffic.n_passes

    @app.callback(Output("c-graph", "figure"), Output("c-error", "children"),
                  Input("c-products", "value"), Input("c-patterns", "value"),
                  Input("c-pass", "value"), *track_states)
    def _compare(products, patterns, show, *args):
        try:
            return compare_figure(dict(zip(_TRACK_FIELDS, args)), products, patterns, show), ""
        except (ValueError, TypeError) as exc:
            return no_update, f"Cannot simulate: {exc}"

    @app.callback(Output("d-graph", "figure"), Output("d-error", "children"),
                  *[Input(f"d-{k}", "value") for k in ("product", "dose", "interval", "apps", "dry",
                                                       "p0", "creepage", "rig")])
    def _twin(*args):
        try:
            return twin_disc_figure(*args), ""
        except (ValueError, TypeError) as exc:
            return no_update, f"Cannot simulate: {exc}"

    @app.callback(Output("k-graph", "figure"), Output("k-error", "children"),
                  *[Input(f"k-{k}", "value") for k in ("product", "mass", "load", "speed", "mu", "kA",
                                                       "kS", "A", "B")])
    def _creep(*args):
        try:
            return creep_figure(*args), ""
        except (ValueError, TypeError) as exc:
            return no_update, f"Cannot compute: {exc}"

    for gid in ("t-track-graph", "t-passes-graph", "c-graph", "d-graph", "k-graph"):
        @app.callback(Output(f"{gid}-dl", "data"), Input(f"{gid}-csv", "n_clicks"),
                      State(gid, "figure"), prevent_initial_call=True)
        def _csv(n, fig, gid=gid):
            return dict(content=figure_csv(fig), filename=f"{gid}.csv")

    @app.callback(Output("t-save-dl", "data"), Input("t-save", "n_clicks"), *track_states,
                  prevent_initial_call=True)
    def _save(n, *args):
        import tomli_w

        from torcreep.studies.scenario import study_to_dict

        try:
            study = _study(dict(zip(_TRACK_FIELDS, args)))
        except (ValueError, TypeError):
            return no_update
        return dict(content=tomli_w.dumps(study_to_dict(study)), filename="scenario.toml")

    @app.callback(*[Output(f"t-{k}", "value") for k in _TRACK_FIELDS],
                  Output("t-error", "children", allow_duplicate=True),
                  Input("t-load-toml", "contents"), prevent_initial_call=True)
    def _load(contents):
        from torcreep.studies.scenario import study_from_dict

        try:
            text = base64.b64decode(contents.split(",", 1)[1]).decode()
            doc = tomllib.loads(text)
            st = study_from_dict(doc, where="uploaded scenario")
        except Exception as exc:  # a bad upload is a message, never a traceback
            return (*[no_update] * len(_TRACK_FIELDS), f"Cannot load the scenario: {exc}")
        sc = st.scenario
        q, v, c = (np.ravel(sc.traffic.per_pass(k))[0] for k in ("Q", "v", "cx"))
        return (sc.product.name, f"{sc.applicator.dose * 1e3:g}g", sc.applicator.every,
                sc.applicator.first_pass, sc.applicator.last_pass, sc.applicator.pickup_efficiency,
                sc.traffic.n_passes, float(q), float(v), float(c), sc.track_length, "")

    @app.callback(Output("m-csv-name", "children"), Input("m-csv", "filename"))
    def _csv_name(name):
        return f" {name}" if name else ""

    @app.callback(Output("m-toml-name", "children"), Input("m-toml", "filename"))
    def _toml_name(name):
        return f" {name}" if name else ""

    @app.callback(Output("m-cause", "children"), Output("m-report", "children"),
                  Output("m-figures", "children"), Output("m-error", "children"),
                  Input("m-run", "n_clicks"), State("m-csv", "contents"), State("m-csv", "filename"),
                  State("m-toml", "contents"), prevent_initial_call=True)
    def _diagnose(n, csv_b64, csv_name, toml_b64):
        from torcreep.diagnosis.diagnose import diagnose
        from torcreep.diagnosis.measured import load_experiment
        from torcreep.diagnosis.report import write_report

        if not csv_b64 or not toml_b64:
            return "", "", [], "Upload both the CSV and the TOML first."
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            (tmp / (csv_name or "data.csv")).write_bytes(base64.b64decode(csv_b64.split(",", 1)[1]))
            (tmp / "meta.toml").write_bytes(base64.b64decode(toml_b64.split(",", 1)[1]))
            try:
                exp = load_experiment(tmp / (csv_name or "data.csv"), tmp / "meta.toml")
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    dg = diagnose(exp)
                write_report(exp, dg, tmp / "out")
            except ValueError as exc:
                return "", "", [], f"Cannot diagnose: {exc}"
            report = (tmp / "out" / "report.md").read_text()
            report = "\n".join(line for line in report.splitlines() if not line.startswith("!["))
            imgs = [html.Img(src="data:image/png;base64," + base64.b64encode(p.read_bytes()).decode(),
                             style={"max-width": "48%", "margin": "4px"})
                    for p in sorted((tmp / "out").glob("*.png"))]
        return f"Cause: {dg.cause}", report, imgs, ""

    return app


class _Server(threading.Thread):
    def __init__(self, app, port):
        from werkzeug.serving import make_server

        super().__init__(daemon=True)
        self.httpd = make_server(HOST, port, app.server, threaded=True)
        self.port = self.httpd.server_port

    def run(self):
        self.httpd.serve_forever()

    def stop(self):
        self.httpd.shutdown()


def serve(port: int | None = None, *, block: bool = True):
    """Serve the explorer on 127.0.0.1 (a free port unless ``port``); returns the server thread."""
    import logging

    logging.getLogger("werkzeug").setLevel(logging.WARNING)  # no line per request
    srv = _Server(create_app(), port or free_port())
    srv.start()
    if block:
        try:
            srv.join()
        except KeyboardInterrupt:  # pragma: no cover
            srv.stop()
    return srv


