# Planner node (gravmad_nodes.planner_node): the plan service (planner + composer).
/**:
  ros__parameters:
    backend: offline                  # offline (deterministic grammar planner) | llm (OpenAI-compatible endpoint)
    llm_config: ""                    # llm: YAML with base_url, model, api_key_env, ...; "" = defaults + GRAVMAD_LLM_*
    fallback: true                    # llm: plan offline when the model gives no usable answer
