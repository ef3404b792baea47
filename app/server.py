"""The identboard server (placeholder page until the desk lands)."""
from __future__ import annotations

import time


def serve(host="127.0.0.1", port=8080, session_file=None, sessions_dir=None, block=True):
    import viser

    server = viser.ViserServer(host=host, port=port, verbose=False)
    server.gui.configure_theme(show_share_button=False)
    server.gui.add_markdown("# identboard\nThe desk is being built.")
    print(f"identboard serving on http://{host}:{server.get_port()}", flush=True)
    if not block:
        return server
    try:
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        server.stop()
    return 0
