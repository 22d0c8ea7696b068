"""What BlueOS and Cockpit read from the console: service metadata and Cockpit's "extras".

Both formats were read from the projects' sources, not guessed:

* BlueOS ``GET /register_service``: the ``ServiceMetadata`` model of BlueOS' helper service
  (``bluerobotics/BlueOS : core/services/helper/main.py``, commit 8e16119e, 2026-08). Required:
  name, description, icon, company, version, webpage, api; optional: route, new_page,
  extra_query, avoid_iframes, sanitized_name, works_in_relative_paths, extras (str → str). The
  helper asks ``/register_service`` of every TCP port listening on 0.0.0.0 or ``::`` only
  (``Helper.LOCALSERVER_CANDIDATES``), so BlueOS never sees a console bound to loopback.
* Cockpit ``GET /cockpit_extras.json`` (the path our metadata's ``extras.cockpit`` names): the
  zod schema ``ExtrasJsonSchema`` (``bluerobotics/cockpit : src/libs/blueos/schemas.ts``,
  commit aa40c07c, 2026-08) and the types in ``src/types/blueos.ts``, ``src/types/widgets.ts``,
  ``src/types/cockpit-actions.ts``. **Keys are camelCase**: Cockpit stopped converting
  snake_case keys in commit 31b62fd2 ("Remove preprocessCamelCase from ExtrasJsonSchema",
  2026-04); camelCase also parses in the versions before it, which converted keys.
  Cockpit fetches the file from ``http://<vehicle>:<port>`` itself, so the URLs in it are
  absolute, built from the request's ``Host``; the HTTP actions send headers verbatim (only url,
  urlParams and body get ``{{ data-lake }}`` substitution, ``src/libs/actions/http-request.ts``),
  so the token cannot be filled in by Cockpit: the ``Authorization`` header carries a
  placeholder for the operator to replace once (docs/console.md).
"""

from __future__ import annotations

from typing import Any

import rovapp

__all__ = [
    "BLUEOS_METADATA_FIELDS",
    "COCKPIT_ACTIONS",
    "TOKEN_PLACEHOLDER",
    "blueos_metadata",
    "cockpit_extras",
]

#: ``ServiceMetadata``'s required fields (BlueOS ``core/services/helper/main.py``).
BLUEOS_METADATA_FIELDS = ("name", "description", "icon", "company", "version", "webpage", "api")
#: What the operator replaces with the token in each Cockpit action's header.
TOKEN_PLACEHOLDER = "Bearer PASTE-THE-CONSOLE-TOKEN-HERE"
#: Cockpit actions offered: (command, label, button, modifier) with Cockpit's standard button
#: numbers (``src/types/joystick.ts`` ``JoystickButton``). All on the shift layer (held with
#: button 0 in Cockpit's "ROV functions mapping", ``src/assets/joystick-profiles.ts``), on
#: buttons that layer leaves free: START on 9 (menu/start), ABORT on 8 (back/view), PAUSE and
#: RESUME on the shoulders 4 and 5. A mission command is never one accidental press.
COCKPIT_ACTIONS: tuple[tuple[str, str, int, str], ...] = (
    ("start", "START mission", 9, "shift"),
    ("pause", "PAUSE mission", 4, "shift"),
    ("resume", "RESUME mission", 5, "shift"),
    ("abort", "ABORT mission", 8, "shift"),
)
_ICON = "mdi-submarine"
_DESCRIPTION = (
    "rovapp mission console: lifecycle state, mission progress, sensor health and sonar; "
    "START, PAUSE, RESUME, ABORT, STOP"
)


def blueos_metadata(base_url: str) -> dict[str, Any]:
    """The BlueOS helper's ``ServiceMetadata`` for the console at ``base_url`` (no trailing /)."""
    return {
        "name": "rovapp",
        "description": _DESCRIPTION,
        "icon": _ICON,
        "company": "rovapp",
        "version": rovapp.__version__,
        "webpage": f"{base_url}/",
        "api": "/api/status",
        # No "route": BlueOS' sidebar then opens the service's own address in a frame
        # (core/frontend/src/App.vue, computed_menu). The page and the extras use absolute
        # URLs of this port, so no BlueOS path proxying (/extensionv2/...).
        "works_in_relative_paths": False,
        "extras": {"cockpit": "/cockpit_extras.json"},
    }


def _action_id(command: str) -> str:
    return f"rovapp-mission-{command}"


def cockpit_extras(base_url: str, token_required: bool) -> dict[str, Any]:
    """Cockpit's extras for the console at ``base_url``: a widget, actions, joystick mappings.

    Args:
        base_url: ``http://host:port`` as Cockpit reached us.
        token_required: add the ``Authorization`` header placeholder to each action.
    """
    version = rovapp.__version__
    headers = {"Authorization": TOKEN_PLACEHOLDER} if token_required else {}
    actions = [
        {
            "id": _action_id(command),
            "name": f"rovapp: {label}",
            "type": "http-request",
            "version": version,
            "config": {
                "name": f"rovapp: {label}",
                "url": f"{base_url}/api/mission/{command}",
                "method": "POST",
                "headers": dict(headers),
                "urlParams": {},
                "body": "",
            },
        }
        for command, label, _, _ in COCKPIT_ACTIONS
    ]
    suggestions = [
        {
            "id": f"rovapp-joystick-{command}",
            "actionProtocol": "cockpit-action",
            "actionName": f"rovapp: {label}",
            "actionId": _action_id(command),
            "button": button,
            "modifierKey": modifier,
            "description": f"{label} (hold shift, then press button {button})",
        }
        for command, label, button, modifier in COCKPIT_ACTIONS
    ]
    return {
        "targetSystem": "Cockpit",
        "targetCockpitApiVersion": "1.0.0",
        "widgets": [
            {
                "name": "rovapp mission console",
                "iframeUrl": f"{base_url}/",
                "iconUrl": f"{base_url}/static/icon.svg",
                "version": version,
                "collapsibleContainerName": "rovapp",
            }
        ],
        "actions": actions,
        "joystickSuggestions": [
            {
                "id": "rovapp-mission",
                "name": "rovapp mission commands",
                "description": "START, PAUSE, RESUME and ABORT of the rovapp mission, on shift",
                "version": version,
                "buttonMappingSuggestions": suggestions,
            }
        ],
    }
