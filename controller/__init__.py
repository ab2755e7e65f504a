"""The operator side: session state machine, CLI, validated configuration and session store."""
