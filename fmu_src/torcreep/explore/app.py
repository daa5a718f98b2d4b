"""``torcreep explore``: a local web app to explore the model (the report's GUI, Figure 46).

Dash (Plotly) serves six pages: Track (Figures 47, 49, 50), Compare (51, 52),
Twin-disc (37, 41), Creep curves (33), Curves (lanes on a track layout:
:mod:`torcreep.explore.curves`) and Measured data (the diagnosis). The
callbacks only call the library. Every plot exports as PNG (Plotly's camera
button) and CSV; a Track scenario saves and loads as the command line's TOML.
The server binds 127.0.0.1 only.
"""

from __future__ import annotations

import base64
import socket
import tempfile
import threading
from pathlib import Path

import numpy as np

from torcreep._validation import toml_module
from torcreep.defaults import DEFAULTS, NOMINAL
from torcreep.errors import TorcreepInputError
from torcreep.explore.inputs import (
    InputError,
    blank,
    collect_warnings,
    figure_csv,
    friendly,
    graph,
    messages,
    num_input,
    passes_list,
    quantity,
    warn_list,
    whole,
)

tomllib = toml_module()

__all__ = ["create_app", "free_port", "serve", "track_figures"]

HOST = "127.0.0.1"


def free_port() -> int:
    """A free TCP port on the loopback interface."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((HOST, 0))
        return s.getsockname()[1]


# --- input reading: units, ranges, friendly messages ------------------------------------

#: Track page field -> (scenario key, label the user sees); the labels name the messages
TRACK_KEYS = {"product": ("product.name", "product"),
              "dose": ("application.dose", "dose"),
              "every": ("application.every", "every n-th axle"),
              "first": ("application.first_pass", "first pass"),
              "last": ("application.last_pass", "last pass"),
              "pickup": ("application.pickup_efficiency", "pick-up efficiency"),
              "passes": ("traffic.passes", "passes"),
              "load": ("traffic.load", "load"),
              "speed": ("traffic.speed", "speed"),
              "creepage": ("traffic.creepage", "creepage"),
              "length": ("track.length", "track length")}


# --- pure figure builders (also used by bench/bench_explore.py) --------------------------

def _study(values: dict):
    from torcreep.studies.scenario import study_from_dict

    doc: dict = {}
    for field_, (key, _label) in TRACK_KEYS.items():
        section, _, k = key.partition(".")
        value = values.get(field_)
        if blank(value):
            raise InputError(f"{TRACK_KEYS[field_][1]} is empty")
        doc.setdefault(section, {})[k] = value
    names = {key: label for key, label in TRACK_KEYS.values()}
    return study_from_dict(doc, where="", names=names)


def track_figures(values: dict, show_pass: int, keep_text: str):
    """Figure 47 (masses and friction for one pass) and Figures 49/50 (friction, several passes)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    from torcreep.sim.field import simulate_field

    study = _study(values)
    P = study.scenario.traffic.n_passes
    keep = sorted(set(passes_list(keep_text)) | {P})
    keep = [k for k in keep if 1 <= k <= P]
    show = min(max(int(show_pass or P), 1), P)
    r = simulate_field(study.scenario, keep=sorted(set(keep) | {show}), summaries=False)
    row = r.kept_passes.index(show)
    f1 = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.1,
                       subplot_titles=(f"a) product on wheel and rail after pass {show}",
                                       f"b) friction, pass {show}"))
    x = r.x.tolist()
    f1.add_trace(go.Scatter(x=x, y=(r.m_wheel[row] * 1e3).tolist(), name="wheel"), 1, 1)
    f1.add_trace(go.Scatter(x=x, y=(r.m_rail[row] * 1e3).tolist(), name="rail"), 1, 1)
    f1.add_trace(go.Scatter(x=x, y=r.mu[row].tolist(), name=f"pass {show}"), 2, 1)
    mu0 = study.scenario.polach.mu0
    f1.add_trace(go.Scatter(x=[x[0], x[-1]], y=[mu0, mu0], name=f"clean rail (mu = {mu0:g})",
                            mode="lines", line=dict(dash="dot", color="grey")), 2, 1)
    f1.update_yaxes(title_text="TOR product mass [g]", row=1, col=1)
    f1.update_yaxes(title_text="coefficient of friction [-]", row=2, col=1)
    f1.update_xaxes(title_text="distance from applicator [m]", row=2, col=1)
    f1.update_layout(height=520, margin=dict(t=40, b=40))
    f2 = go.Figure()
    for k in keep:
        f2.add_trace(go.Scatter(x=x, y=r.mu[r.kept_passes.index(k)].tolist(), name=f"pass {k}"))
    f2.add_trace(go.Scatter(x=[x[0], x[-1]], y=[mu0, mu0], name=f"clean rail (mu = {mu0:g})",
                            mode="lines", line=dict(dash="dot", color="grey")))
    f2.update_layout(height=360, xaxis_title="distance from applicator [m]",
                     yaxis_title="coefficient of friction [-]",
                     title="friction along the track for selected passes", margin=dict(t=40))
    return f1, f2, study


def _patterns(text: str, density: float):
    from torcreep.sim.field import Applicator
    from torcreep.studies.scenario import parse_mass

    out = []
    for item in [t for t in (text or "").split(",") if t.strip()]:
        dose, _, every = item.strip().partition("/")
        n = whole(every or 1, f"pattern {item.strip()!r}: every", 1)
        m = parse_mass(dose.strip(), f"pattern {item.strip()!r}: dose", density=density)
        if not m > 0:
            raise InputError(f"pattern {item.strip()!r}: dose = {dose.strip()} is outside the "
                             "accepted range > 0 kg")
        out.append(Applicator(m, n))
    return out


def compare_figure(values: dict, products, patterns_text: str, show_pass: int):
    """Figures 51 and 52: products and application patterns, friction along the track."""
    import dataclasses

    import plotly.graph_objects as go

    from torcreep.products.catalogue import get_product
    from torcreep.sim.field import simulate_field

    study = _study(values)
    sc = study.scenario
    P = sc.traffic.n_passes
    show = whole(show_pass if not blank(show_pass) else P, "pass", 1)
    if show > P:
        raise InputError(f"pass = {show} is outside the accepted range [1, {P}] (the Track "
                         "page's passes)")
    apps = _patterns(patterns_text, sc.product.density)
    fig = go.Figure()
    for name in products or []:
        product = get_product(name)
        app = dataclasses.replace(sc.applicator, dose=study.dose_for(product))
        r = simulate_field(dataclasses.replace(sc, product=product, applicator=app), keep=[show],
                           summaries=False)
        fig.add_trace(go.Scatter(x=r.x.tolist(), y=r.mu[0].tolist(),
                                 name=f"{name}, {app.dose * 1e3:g} g every {app.every}, "
                                      f"pass {show}"))
    for app in apps:
        r = simulate_field(dataclasses.replace(sc, applicator=app), keep=[show], summaries=False)
        fig.add_trace(go.Scatter(x=r.x.tolist(), y=r.mu[0].tolist(),
                                 name=f"{app.dose * 1e3:g} g every {app.every}, pass {show}"))
    fig.update_layout(height=420, xaxis_title="distance from applicator [m]",
                      yaxis_title="coefficient of friction [-]", title="compared", margin=dict(t=40))
    return fig


def twin_disc_figure(product, dose_text, interval, apps, dry, p0_mpa, creepage, rig_factor):
    """Figures 37 and 41: friction and adhesion against load cycles for an application schedule.

    ``p0_mpa`` is in MPa when it is a bare number ("1500"); text with a unit is
    read as such ("1.5GPa").
    """
    import plotly.graph_objects as go

    from torcreep.products.catalogue import get_product
    from torcreep.sim.twindisc import TwinDiscRig, simulate_twin_disc
    from torcreep.studies.scenario import parse_mass

    prod = get_product(product)
    if blank(dose_text):
        raise InputError("dose is empty")
    dose = parse_mass(dose_text, "dose", density=prod.density)
    if not dose > 0:
        raise InputError(f"dose = {dose_text} is outside the accepted range > 0 kg")
    interval = whole(interval, "every [cycles]", 1)
    apps = whole(apps, "applications", 1)
    dry = whole(dry, "dry cycles first", 0)
    p0 = quantity(p0_mpa, "pressure", "p0", scale=1e6, lo=0.0, hi=1e10, lo_open=True,
                  bare_unit="MPa")
    cx = quantity(creepage, "ratio", "creepage", lo=-1.0, hi=1.0, percent_hint=True)
    rig = quantity(rig_factor, "ratio", "rig factor on mass", lo=0.0, lo_open=True)
    n = dry + interval * apps + 3 * interval
    applied = np.zeros(n)
    applied[dry + interval * np.arange(apps)] = dose
    r = simulate_twin_disc(prod, applied, cx, p0, rig=TwinDiscRig(rig_factor=rig))
    fig = go.Figure()
    cycles = np.arange(n).tolist()
    fig.add_trace(go.Scatter(x=cycles, y=r.mu.tolist(), name="coefficient of friction"))
    fig.add_trace(go.Scatter(x=cycles, y=r.adhesion.tolist(), name="adhesion T/N"))
    fig.update_layout(height=420, xaxis_title="load cycles [-]",
                      yaxis_title="coefficient of friction, adhesion [-]",
                      title=f"{product}: {dose * 1e3:g} g every {interval} cycles, "
                            f"p0 = {p0 / 1e6:g} MPa", margin=dict(t=40))
    return fig


def creep_figure(product, mass_g, load, speed, mu_clean, kA, kS, A, B):
    """Figure 33: clean and product creep curves (Eq. 2) at a product mass and load.

    ``mass_g`` is in grams when a bare number, ``load`` in N, ``speed`` in m/s;
    text with a unit is read as such.
    """
    import plotly.graph_objects as go

    from torcreep.physics.creep import WheelRailGeometry, adhesion_coefficient, tor_creep_force_vec
    from torcreep.physics.polach import PolachParameters
    from torcreep.physics.tor import capped_mass, tor_friction_coefficient
    from torcreep.products.catalogue import get_product

    p = get_product(product)
    mass = quantity(mass_g, "mass", "product mass", scale=1e-3, lo=0.0, bare_unit="g")
    Q = quantity(load, "force", "load", lo=0.0, lo_open=True, unit="N")
    v = quantity(speed, "speed", "speed", lo=0.0, unit="m/s")
    params = PolachParameters(*(quantity(val, "ratio", name) for val, name in
                                ((mu_clean, "mu_clean"), (kA, "kA"), (kS, "kS"), (A, "A"))),
                              quantity(B, "ratio", "B", lo=0.0, unit="s/m"))
    a, b = WheelRailGeometry().semi_axes(Q)
    s = np.linspace(0.0, 0.06, 121)
    mu = tor_friction_coefficient(capped_mass(mass, p.kx), params.mu0, p.mu_TOR, p.km)
    fig = go.Figure()
    for label, m in (("clean", params.mu0), (f"{product} {mass * 1e3:g} g (mu = {mu:.3f})", mu)):
        Fx, Fy = tor_creep_force_vec(Q, v, s, 0.0, 0.0, m, a, b, params=params)
        fig.add_trace(go.Scatter(x=(s * 100).tolist(),
                                 y=adhesion_coefficient(Fx, Fy, Q).tolist(), name=label))
    fig.update_layout(height=420, xaxis_title="creepage [%]", yaxis_title="adhesion T/N [-]",
                      title="creep curves (Polach, scaled by Eq. 2)", margin=dict(t=40))
    return fig


# --- the app -----------------------------------------------------------------------------

TRACK_DEFAULTS = dict(product="FM-A", dose=f"{NOMINAL.dose * 1e3:g}g", every=1, first=1, last=0,
                      pickup=1.0, passes=NOMINAL.passes, load=f"{NOMINAL.wheel_load:g}",
                      speed=f"{NOMINAL.speed:g}", creepage=NOMINAL.creepage,
                      length=f"{NOMINAL.track_length:g}")
_TRACK_FIELDS = list(TRACK_DEFAULTS)


def create_app():
    """The Dash app (not started): six pages, each a layout and its callbacks."""
    from dash import Dash, dcc, html

    from torcreep.explore.curves import curve_tab, register_curve_callbacks
    from torcreep.products.catalogue import load_catalogue

    products = list(load_catalogue())
    app = Dash(__name__, title="torcreep explorer")
    app.layout = html.Div([
        html.H2("torcreep explorer: top-of-rail products on the wheel-rail contact"),
        dcc.Tabs(id="tabs", value="track", children=[
            dcc.Tab(label="Track", value="track", children=_track_page(products)),
            dcc.Tab(label="Compare", value="compare", children=_compare_page(products)),
            dcc.Tab(label="Twin-disc", value="twindisc", children=_twin_page(products)),
            dcc.Tab(label="Creep curves", value="creep", children=_creep_page(products)),
            dcc.Tab(label="Curves", value="curves", children=curve_tab(products)),
            dcc.Tab(label="Measured data", value="measured", children=_measured_page())])],
        style={"font-family": "sans-serif", "margin": "10px"})

    _register_track_callbacks(app)
    _register_figure_callbacks(app)
    _register_measured_callbacks(app)
    register_curve_callbacks(app)  # the Curves page (lanes, layout, wander, edge share)
    return app


def _track_page(products):
    """The Track page: a study's inputs, Figures 47, 49 and 50, save and load."""
    from dash import dcc, html

    d = TRACK_DEFAULTS
    return html.Div([
        html.Div([
            html.Label(["product ", dcc.Dropdown(products, d["product"], id="t-product",
                                                 clearable=False, style={"width": "180px"})],
                       style={"display": "inline-block", "margin-right": "10px"}),
            num_input("t-dose", d["dose"], "dose (0.2g, 200mg, 3ml) ", width=8),
            num_input("t-every", d["every"], "every n-th axle "),
            num_input("t-first", d["first"], "first pass "),
            num_input("t-last", d["last"], "last pass (0: none) "),
            num_input("t-pickup", d["pickup"], "pick-up efficiency [-] (or 90%) "),
            num_input("t-passes", d["passes"], "passes ", width=7),
            num_input("t-load", d["load"], "load [N] (or 80kN) ", width=8),
            num_input("t-speed", d["speed"], "speed [m/s] (or 36km/h) ", width=8),
            num_input("t-creepage", d["creepage"], "creepage [-] (or 5%) "),
            num_input("t-length", d["length"], "track [m] (or 1.5km) ", width=7),
            num_input("t-keep", "1,10,50,100", "passes shown ", width=14),
        ]),
        *messages("t"),
        html.Label(["pass shown in a) and b): ", dcc.Slider(1, 100, 1, value=100, id="t-pass",
                                                            marks=None, tooltip={"always_visible": False})]),
        graph("t-track-graph"), graph("t-passes-graph"),
        html.Div([html.Button("Save scenario (TOML)", id="t-save"), dcc.Download(id="t-save-dl"),
                  dcc.Upload(html.Button("Load scenario (TOML)"), id="t-load-toml")]),
    ])


def _compare_page(products):
    """The Compare page: products and patterns on the Track page's traffic (51, 52)."""
    from dash import dcc, html

    return html.Div([
        dcc.Checklist(products, ["FM-A", "FM-B", "TOR-oil"], id="c-products", inline=True),
        num_input("c-patterns", "0.05g/1, 0.2g/4", "patterns (dose/every) ", width=30),
        num_input("c-pass", 100, "pass ", width=7),
        *messages("c"),
        html.P("Uses the Track page's traffic and track."), graph("c-graph")])


def _twin_page(products):
    """The Twin-disc page (Figures 37, 41)."""
    from dash import dcc, html

    return html.Div([
        html.Label(["product ", dcc.Dropdown(products, "FM-A", id="d-product", clearable=False,
                                             style={"width": "180px"})]),
        num_input("d-dose", "0.05g", "dose (0.05g, 50mg) ", width=8),
        num_input("d-interval", 3000, "every [cycles] ", width=8),
        num_input("d-apps", 5, "applications "),
        num_input("d-dry", 1000, "dry cycles first ", width=8),
        num_input("d-p0", 1500, "p0 [MPa] (or 1.5GPa) ", width=8),
        num_input("d-creepage", 0.01, "creepage [-] (or 1%) "),
        num_input("d-rig", 5, "rig factor on mass [-] "),
        *messages("d"), graph("d-graph")])


def _creep_page(products):
    """The Creep curves page (Figure 33)."""
    from dash import dcc, html

    return html.Div([
        html.Label(["product ", dcc.Dropdown(products, "FM-A", id="k-product", clearable=False,
                                             style={"width": "180px"})]),
        num_input("k-mass", 0.1, "product mass [g] (or 100mg) "),
        num_input("k-load", f"{NOMINAL.wheel_load:g}", "load [N] (or 80kN) ", width=8),
        num_input("k-speed", f"{NOMINAL.speed:g}", "speed [m/s] (or 36km/h) ", width=8),
        num_input("k-mu", DEFAULTS.mu_clean, "mu_clean [-] "),
        num_input("k-kA", DEFAULTS.polach_kA, "kA [-] "),
        num_input("k-kS", DEFAULTS.polach_kS, "kS [-] "),
        num_input("k-A", DEFAULTS.polach_A, "A [-] "),
        num_input("k-B", DEFAULTS.polach_B, "B [s/m] "),
        *messages("k"), graph("k-graph")])


def _measured_page():
    """The Measured data page: upload, diagnose, download."""
    from dash import dcc, html

    return html.Div([
        html.P("Upload a measured CSV and its TOML (docs/measured.md), then run the diagnosis."),
        dcc.Upload(html.Button("Measurements (CSV)"), id="m-csv"), html.Span(id="m-csv-name"),
        dcc.Upload(html.Button("Meta (TOML)"), id="m-toml"), html.Span(id="m-toml-name"),
        html.Button("Run diagnosis", id="m-run"),
        dcc.Store(id="m-files"),
        dcc.Loading(html.Div([html.H3(id="m-cause"),
                              *messages("m"),
                              html.Div([html.Button(f"Download {name}", id=f"m-dl-{i}")
                                        for i, name in enumerate(DIAGNOSIS_FILES)],
                                       id="m-downloads", style={"display": "none"}),
                              *[dcc.Download(id=f"m-dl-{i}-data") for i in range(len(DIAGNOSIS_FILES))],
                              dcc.Markdown(id="m-report"), html.Div(id="m-figures")]))])


def _register_track_callbacks(app):
    """The Track page's figures, its scenario saved and loaded as TOML."""
    from dash import Input, Output, State, no_update

    track_inputs = [Input(f"t-{k}", "value") for k in _TRACK_FIELDS]
    track_states = [State(f"t-{k}", "value") for k in _TRACK_FIELDS]

    @app.callback(Output("t-track-graph", "figure"), Output("t-passes-graph", "figure"),
                  Output("t-error", "children"), Output("t-warn", "children"),
                  Output("t-pass", "max"),
                  *track_inputs, Input("t-pass", "value"), Input("t-keep", "value"))
    def _track(*args):
        values = dict(zip(_TRACK_FIELDS, args[:len(_TRACK_FIELDS)]))
        try:
            (f1, f2, study), warns = collect_warnings(track_figures, values, args[-2], args[-1])
        except Exception as exc:  # a message on the page, never a traceback
            return no_update, no_update, friendly(exc), [], no_update
        return f1, f2, "", warn_list(warns), study.scenario.traffic.n_passes

    @app.callback(Output("t-save-dl", "data"), Output("t-error", "children", allow_duplicate=True),
                  Input("t-save", "n_clicks"), *track_states, prevent_initial_call=True)
    def _save(n, *args):
        import tomli_w

        from torcreep.studies.scenario import study_to_dict

        try:
            study, _ = collect_warnings(_study, dict(zip(_TRACK_FIELDS, args)))
        except Exception as exc:
            return no_update, friendly(exc, "Cannot save the scenario")
        return dict(content=tomli_w.dumps(study_to_dict(study)), filename="scenario.toml"), ""

    @app.callback(*[Output(f"t-{k}", "value") for k in _TRACK_FIELDS],
                  Output("t-error", "children", allow_duplicate=True),
                  Input("t-load-toml", "contents"), State("t-load-toml", "filename"),
                  prevent_initial_call=True)
    def _load(contents, filename):
        from torcreep.studies.scenario import study_from_dict

        where = f"scenario '{filename or 'upload'}'"
        try:
            text = base64.b64decode(contents.split(",", 1)[1]).decode("utf-8")
            doc = tomllib.loads(text)
            st, _ = collect_warnings(study_from_dict, doc, where=where)
        except UnicodeDecodeError:
            return (*[no_update] * len(_TRACK_FIELDS), f"Cannot load {where}: not a text file")
        except tomllib.TOMLDecodeError as exc:
            return (*[no_update] * len(_TRACK_FIELDS), f"Cannot load {where}: not valid TOML ({exc})")
        except Exception as exc:  # a bad upload is a message, never a traceback
            return (*[no_update] * len(_TRACK_FIELDS), friendly(exc, "Cannot load the scenario"))
        sc = st.scenario
        q, v, c = (np.ravel(sc.traffic.per_pass(k))[0] for k in ("Q", "v", "cx"))
        return (sc.product.name, f"{sc.applicator.dose * 1e3:g}g", sc.applicator.every,
                sc.applicator.first_pass, sc.applicator.last_pass, sc.applicator.pickup_efficiency,
                sc.traffic.n_passes, f"{float(q):g}", f"{float(v):g}", f"{float(c):g}",
                f"{sc.track_length:g}", "")


def _register_figure_callbacks(app):
    """The Compare, Twin-disc and Creep pages' figures, and every figure's CSV."""
    from dash import Input, Output, State, no_update

    track_states = [State(f"t-{k}", "value") for k in _TRACK_FIELDS]

    @app.callback(Output("c-graph", "figure"), Output("c-error", "children"),
                  Output("c-warn", "children"),
                  Input("c-products", "value"), Input("c-patterns", "value"),
                  Input("c-pass", "value"), *track_states)
    def _compare(products, patterns, show, *args):
        try:
            fig, warns = collect_warnings(compare_figure, dict(zip(_TRACK_FIELDS, args)), products,
                                          patterns, show)
        except Exception as exc:
            return no_update, friendly(exc), []
        return fig, "", warn_list(warns)

    @app.callback(Output("d-graph", "figure"), Output("d-error", "children"),
                  Output("d-warn", "children"),
                  *[Input(f"d-{k}", "value") for k in ("product", "dose", "interval", "apps", "dry",
                                                       "p0", "creepage", "rig")])
    def _twin(*args):
        try:
            fig, warns = collect_warnings(twin_disc_figure, *args)
        except Exception as exc:
            return no_update, friendly(exc), []
        return fig, "", warn_list(warns)

    @app.callback(Output("k-graph", "figure"), Output("k-error", "children"),
                  Output("k-warn", "children"),
                  *[Input(f"k-{k}", "value") for k in ("product", "mass", "load", "speed", "mu", "kA",
                                                       "kS", "A", "B")])
    def _creep(*args):
        try:
            fig, warns = collect_warnings(creep_figure, *args)
        except Exception as exc:
            return no_update, friendly(exc, "Cannot compute"), []
        return fig, "", warn_list(warns)

    for gid in ("t-track-graph", "t-passes-graph", "c-graph", "d-graph", "k-graph"):
        @app.callback(Output(f"{gid}-dl", "data"), Input(f"{gid}-csv", "n_clicks"),
                      State(gid, "figure"), prevent_initial_call=True)
        def _csv(n, fig, gid=gid):
            return dict(content=figure_csv(fig), filename=f"{gid.removesuffix('-graph')}.csv")


def _register_measured_callbacks(app):
    """The Measured data page: the diagnosis of the uploads and its downloads."""
    from dash import Input, Output, State, html, no_update

    @app.callback(Output("m-csv-name", "children"), Input("m-csv", "filename"))
    def _csv_name(name):
        return f" {name}" if name else ""

    @app.callback(Output("m-toml-name", "children"), Input("m-toml", "filename"))
    def _toml_name(name):
        return f" {name}" if name else ""

    @app.callback(Output("m-cause", "children"), Output("m-report", "children"),
                  Output("m-figures", "children"), Output("m-error", "children"),
                  Output("m-warn", "children"), Output("m-files", "data"),
                  Output("m-downloads", "style"),
                  Input("m-run", "n_clicks"), State("m-csv", "contents"), State("m-csv", "filename"),
                  State("m-toml", "contents"), State("m-toml", "filename"), prevent_initial_call=True)
    def _diagnose(n, csv_b64, csv_name, toml_b64, toml_name):
        hidden = {"display": "none"}
        if not csv_b64 or not toml_b64:
            return "", "", [], "Upload both the CSV and the TOML first.", [], None, hidden
        try:
            result, warns = collect_warnings(diagnose_upload, csv_b64, csv_name, toml_b64, toml_name)
        except Exception as exc:
            return "", "", [], friendly(exc, "Cannot diagnose"), [], None, hidden
        cause, files, pngs = result
        report = "\n".join(line for line in files["report.md"].splitlines()
                           if not line.startswith("!["))
        imgs = [html.Img(src="data:image/png;base64," + b64, style={"max-width": "48%", "margin": "4px"})
                for b64 in pngs]
        return (f"Cause: {cause}", report, imgs, "", warn_list(warns), files,
                {"display": "block", "margin": "6px 0"})

    for i, name in enumerate(DIAGNOSIS_FILES):
        @app.callback(Output(f"m-dl-{i}-data", "data"), Input(f"m-dl-{i}", "n_clicks"),
                      State("m-files", "data"), prevent_initial_call=True)
        def _download(n, files, name=name):
            if not files or name not in files:
                return no_update
            return dict(content=files[name], filename=name)



#: the diagnosis files the Measured data page offers for download
DIAGNOSIS_FILES = ("report.md", "model.toml", "diagnosis.json")


def diagnose_upload(csv_b64: str, csv_name: str | None, toml_b64: str, toml_name: str | None):
    """Diagnose uploaded files; returns (cause, {report.md, model.toml, diagnosis.json: text}, [PNG base64]).

    Messages name the uploaded files, never the server's temporary folder.
    """
    from torcreep.diagnosis.diagnose import diagnose
    from torcreep.diagnosis.measured import load_experiment
    from torcreep.diagnosis.report import write_report

    csv_name = Path(csv_name or "data.csv").name
    toml_name = Path(toml_name or "meta.toml").name
    with tempfile.TemporaryDirectory(prefix="torcreep-upload-") as tmp:
        folder = Path(tmp)
        try:
            (folder / csv_name).write_bytes(base64.b64decode(csv_b64.split(",", 1)[1]))
            (folder / toml_name).write_bytes(base64.b64decode(toml_b64.split(",", 1)[1]))
            exp = load_experiment(folder / csv_name, folder / toml_name)
            dg = diagnose(exp)
            write_report(exp, dg, folder / "out")
        except ValueError as exc:
            text = str(exc).replace(str(folder) + "/", "").replace(str(folder), "")
            raise InputError(text) from None
        files = {name: (folder / "out" / name).read_text() for name in DIAGNOSIS_FILES}
        pngs = [base64.b64encode(p.read_bytes()).decode()
                for p in sorted((folder / "out").glob("*.png"))]
    return dg.cause, files, pngs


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
    if port is not None and (isinstance(port, bool) or not isinstance(port, int)
                             or not 1 <= port <= 65535):
        raise TorcreepInputError(f"port = {port!r} is outside the accepted range [1, 65535]")
    srv = _Server(create_app(), port or free_port())
    srv.start()
    if block:
        try:
            srv.join()
        except KeyboardInterrupt:  # pragma: no cover
            srv.stop()
    return srv


