"""Rich display in Jupyter (issue 29): every result's ``_repr_html_`` is well-formed HTML (the
standard library's parser, tags balanced), names its key numbers as they are formatted, escapes
user strings, and computes nothing deferred (an estimate's covariance stays pending)."""
from __future__ import annotations

import html
import re
from html.parser import HTMLParser

import control
import numpy as np
import pytest

from boards.items import DataItem, ModelItem
from boards.session import Session
from engines import display as dsp
from engines import evaluate, freqid, robust, select, simulate
from engines.data import FreqData, TimeData
from engines.estimate import ARX, Estimate

#: elements that have no closing tag
VOID = {"img", "br", "hr", "meta", "input", "link", "col", "wbr"}
EVIL = "<script>alert('x')</script>"


class _Balance(HTMLParser):
    def __init__(self):
        super().__init__(convert_charrefs=True)
        self.stack, self.errors, self.tags, self.text = [], [], [], []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))
        if tag not in VOID:
            self.stack.append(tag)

    def handle_startendtag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_endtag(self, tag):
        if not self.stack or self.stack[-1] != tag:
            self.errors.append(f"</{tag}> closes {self.stack[-1:] or 'nothing'}")
        else:
            self.stack.pop()

    def handle_data(self, data):
        self.text.append(data)


def parse(markup: str) -> _Balance:
    """Parse ``markup``; fail on unbalanced tags or any <script> element."""
    assert isinstance(markup, str) and markup.startswith("<div")
    p = _Balance()
    p.feed(markup)
    p.close()
    assert not p.errors and not p.stack, (p.errors, p.stack)
    assert not any(t == "script" for t, _ in p.tags), "no script element in a display"
    return p


def cells(markup: str) -> list[str]:
    """The text of every <td>/<th> cell (entities decoded)."""
    return [html.unescape(re.sub(r"<[^>]+>", "", c)) for c in re.findall(r"<t[dh][^>]*>(.*?)</t[dh]>", markup, re.S)]


def shown(obj) -> list[str]:
    """The cells of ``obj``'s display, after checking that it parses."""
    out = obj._repr_html_()
    parse(out)
    return cells(out)


def test_the_checker_can_fail():
    with pytest.raises(AssertionError):
        parse("<div><table><tr><td>x</tr></table></div>")
    with pytest.raises(AssertionError):
        parse("<div><script>alert(1)</script></div>")
    assert "&lt;" in dsp.esc("<") and dsp.esc(dsp.HTML("<b>")) == "<b>"


@pytest.fixture(scope="module")
def maglev():
    data, info = simulate.maglev_experiment(seed=1)
    return data, info["controller"]


@pytest.fixture(scope="module")
def arx():
    rng = np.random.default_rng(0)
    u = rng.standard_normal(300)
    y = np.convolve(u, [0.0, 0.5, 0.3])[:300] + 0.01 * rng.standard_normal(300)
    data = TimeData(u, y, Ts=0.1, name="run " + EVIL)
    return data, ARX(2, 2, 1).fit(data)


def test_estimate_table_names_its_numbers_and_escapes(arx):
    data, est = arx
    out = est._repr_html_()
    p = parse(out)
    c = cells(out)
    assert ["structure", "ARX(2,2,1)"] == c[c.index("structure"):c.index("structure") + 2]
    assert f"{dsp.num(est.fit)} %" in c and dsp.num(est.loss) in c
    for name, value, sd in zip(("a1", "a2", "b1", "b2"), est.parameters, est.std):
        i = c.index(name)
        assert c[i + 1:i + 3] == [dsp.num(value), f"± {dsp.num(sd, 2)}"]
    assert any(x.startswith("stable; discrete, Ts = 0.1") for x in c)
    poles = np.round(est.model.poles(), 4)
    assert c[c.index("poles") + 1] == dsp.nums(poles, 4)
    assert EVIL not in out and "run " + EVIL in "".join(p.text)   # shown as text, not as markup
    assert "<details>" in out and "settings" in out


def test_unstable_model_says_so():
    est = Estimate(model=control.tf([1.0], [1.0, -1.2], 1.0), method="x", parameters=np.array([-1.2]))
    c = cells(est._repr_html_())
    assert c[c.index("stability") + 1].startswith("unstable (1 unstable pole)")


def test_deferred_covariance_is_not_computed_on_display():
    calls = []
    est = Estimate(model=control.tf([0.5], [1.0, -0.5], 1.0), method="deferred <b>", parameters=np.array([0.5, -0.5]),
                   fit=90.0, data_name=EVIL)
    est.defer(lambda e: (calls.append(1), setattr(e, "covariance", np.eye(2))))
    out = est._repr_html_()
    parse(out)
    assert calls == [] and est.deferred
    assert "call .std / .covariance" in out and EVIL not in out and "deferred &lt;b&gt;" in out
    assert est.std is not None and calls == [1] and not est.deferred   # the covariance still works
    c = cells(est._repr_html_())
    assert c[c.index("theta1") + 1:c.index("theta1") + 3] == ["0.5", "± 1"]


def test_freqid_estimate_displays_without_its_covariance():
    w = np.logspace(-1, 1, 60)
    H = np.asarray(control.tf([1.0], [1, 0.4, 1])(1j * w)).ravel()
    est = freqid.fit_ls(FreqData(w, H, name="frf"), 2, 0)
    assert est.deferred
    out = est._repr_html_()
    parse(out)
    assert est.deferred and "call .std / .covariance" in out
    assert "na=2, nb=0" in cells(out) and "stable; continuous" in cells(out)


def test_scan_marks_the_chosen_structure(maglev):
    data, _ = maglev
    sc = select.scan(data, "ARX", na=range(1, 4), nb=range(1, 3), nk=1)
    out = sc._repr_html_()
    parse(out)
    chosen = re.findall(r'<tr class="chosen">(.*?)</tr>', out)
    assert len(chosen) == 1
    row = sc.table[sc.best_index]
    assert cells(chosen[0])[:4] == [sc.label(sc.best_index), str(row["n_parameters"]), dsp.num(row["loss"]),
                                    dsp.num(row["criterion"])]
    orders = [row[k] for k in ("na", "nb", "nk")]
    assert f"ARX({','.join(map(str, orders))}): {sc.label(sc.best_index)}" in cells(out)
    assert len(re.findall(r"<tr", out)) == 4 + 1 + len(sc.table)   # head table, header row, every candidate


def test_large_scan_shows_the_best_rows():
    rng = np.random.default_rng(1)
    u = rng.standard_normal(400)
    d = TimeData(u, np.convolve(u, [0.0, 1.0, 0.5])[:400] + 0.1 * rng.standard_normal(400))
    sc = select.scan(d, "ARX", na=range(0, 7), nb=range(1, 8), nk=range(0, 2))
    assert len(sc.table) > dsp.MAX_ROWS
    out = sc._repr_html_()
    parse(out)
    assert out.count('<tr class="chosen">') == 1 and f"… {len(sc.table) - dsp.MAX_ROWS} more" in out


def test_residual_test_verdicts(arx, maglev):
    data, est = arx
    good = evaluate.residual_test(est, data)
    bad = evaluate.residual_test(ARX(1, 1, 1).fit(maglev[0]), maglev[0])
    assert good.passed and not bad.passed
    for rt, verdict in ((good, "passed"), (bad, "failed")):
        out = rt._repr_html_()
        parse(out)
        c = cells(out)
        assert c[c.index("result") + 1] == verdict
        assert c[c.index("whiteness") + 1] == ("white" if rt.white else "not white")
        assert dsp.num(rt.whiteness) in c[c.index("whiteness statistic") + 1]
        assert f"limit {dsp.num(rt.whiteness_limit)}" in c[c.index("whiteness statistic") + 1]
        assert f"limit {dsp.num(rt.independence_limit)}" in c[c.index("independence statistic") + 1]


def test_robust_results_name_their_numbers(maglev):
    data, rst = maglev
    filt = robust.data_filter(data, rst, structure="armax", order=2)
    ls = robust.filtered_ls(data, rst, filt)
    ell = robust.ellipsoid(ls, 0.99)
    val = robust.validate(ls, filt)
    des = robust.design(ls.theta, ell.P, robust.DRegion(0.05, 0.7), Rfix=[1, -1])
    outs = {type(o).__name__: o._repr_html_() for o in (filt, ls, ell, val, des)}
    for out in outs.values():
        parse(out)
    c = cells(outs["FilteredLS"])
    std = np.sqrt(np.diag(ls.covariance))
    for name, value, sd in zip(("beta", "gamma"), ls.theta, std):
        assert c[c.index(name) + 1:c.index(name) + 3] == [dsp.num(value), f"± {dsp.num(sd, 2)}"]
    assert dsp.num(ls.V) in c
    c = cells(outs["Ellipsoid"])
    assert c[c.index("confidence") + 1] == "0.99" and dsp.num(ell.chi2) in c
    assert c[c.index("beta") + 1] == dsp.num(ell.center[0])
    c = cells(outs["Design"])
    assert c[c.index("robust margin") + 1] == dsp.num(des.margin)
    assert c[c.index("robust performance") + 1].startswith("yes" if des.feasible else "no")
    assert dsp.nums(np.round(des.poles, 4), 4) in c[c.index("nominal closed-loop poles") + 1]
    c = cells(outs["DataFilter"])
    assert dsp.nums(np.round(filt.poles, 4), 4) in c[c.index("poles of A_c*") + 1]
    c = cells(outs["Validation"])
    assert c[c.index("verdict") + 1] == ("close" if val.close else "not close") and dsp.num(val.delta) in c


def test_steps_8_9_and_sample_check_name_their_numbers():
    from engines.scenarios import maglev_experiment

    d, info = maglev_experiment(seed=1)
    K0 = info["controller"]
    ls = robust.filtered_ls(d, K0, robust.data_filter(d, K0))
    ell = robust.ellipsoid(ls, 0.99)
    region = robust.DRegion(0.05, 0.7)
    des = robust.design(ls.theta, ell, region, Rfix=[1, -1], Sfix=[1, 1])
    d2, _ = maglev_experiment(seed=2, controller=des.controller)
    im = robust.internal_model(d2, des.controller, ls.theta, deg_q=1, Rfix=[1], Sfix=[1, 1])
    d3, _ = maglev_experiment(seed=2, controller=im.controller)
    cmp_ = robust.unmodeled_comparison(d2, d3, des.controller, im.controller, ls.theta, skip=20)
    chk = robust.sample_check(des.controller, ell, region, n=200)
    c = shown(im)
    for i, (q, sd) in enumerate(zip(im.theta_Q, im.std)):
        assert c[c.index(f"q{i}") + 1:c.index(f"q{i}") + 3] == [dsp.num(q), f"± {dsp.num(sd, 2)}"]
    assert c[c.index("STD(e_u) after") + 1] == dsp.num(im.std_after)
    c = shown(cmp_)
    assert c[c.index("reduction") + 1] == f"{dsp.num(100 * cmp_.reduction, 3)} %"
    c = shown(chk)
    assert c[c.index("outside D") + 1] == str(chk.n_outside) and c[c.index("samples") + 1] == "200"


def test_session_lists_every_item_with_its_icon():
    s = Session.demo()
    out = s._repr_html_()
    p = parse(out)
    imgs = [a for t, a in p.tags if t == "img"]
    items = s.items()
    assert len(imgs) == len(items) > 0
    assert all(a["src"].startswith("data:image/png;base64,") and a["width"] == "48" for a in imgs)
    c = cells(out)
    for it in items:
        assert it.name in c
    working = s.find(s.slots["working_data"]).name
    assert c[c.index(working) + 2] == "working data"


def test_session_escapes_item_names():
    s = Session()
    d = s.add(DataItem(TimeData(np.arange(40.0) % 7, np.arange(40.0) % 5, name="d")))
    s.rename(d.id, EVIL)
    m = s.identify_open_loop(ARX(1, 1, 1))
    assert isinstance(m, ModelItem)
    out = s._repr_html_()
    p = parse(out)
    assert EVIL not in out and EVIL in "".join(p.text)
    assert len([t for t, _ in p.tags if t == "img"]) == 2
