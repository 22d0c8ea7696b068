"""The mission lifecycle: an operator starts, pauses, resumes, aborts and stops; a pilot takes over.

* :mod:`rovapp.lifecycle.states` — states, commands and the one command interface;
* :mod:`rovapp.lifecycle.takeover` — tells a pilot's input from rovapp's own (RC_CHANNELS);
* :mod:`rovapp.lifecycle.controller` — the service that owns the state and carries out commands;
* :mod:`rovapp.lifecycle.config` — ``[app.takeover]``.

See ``docs/operator.md``.
"""
