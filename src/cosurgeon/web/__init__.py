"""A study in the browser: remote participants run a protocol from a web page, on the server's controller and database.

- :mod:`~cosurgeon.web.access`: the experimenter's token and the participants' links (in the study database);
- :mod:`~cosurgeon.web.operator`: the page's input as an Operator, the late-input rule, latency and dropped frames;
- :mod:`~cosurgeon.web.scene`: the MuJoCo model's geometry and the bodies' poses, as the page draws them;
- :mod:`~cosurgeon.web.forms`: the study's questionnaires on the page;
- :mod:`~cosurgeon.web.session`: a participant's timeline, and one trial on the study's execution path;
- :mod:`~cosurgeon.web.app`: the Starlette routes and the trial's WebSocket; :mod:`~cosurgeon.web.server`: serve it;
- :mod:`~cosurgeon.web.bench`: simulated browser clients against a real server.

Needs the ``web`` extra (``pip install 'cosurgeon[web]'``). See docs/web-study.md.
"""
